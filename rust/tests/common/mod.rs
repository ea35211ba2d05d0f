//! What the integration tests share: the proptest configuration and the
//! vector arithmetic the cases are built with.

// Each test crate compiles this module and uses part of it.
#![allow(dead_code)]

use proptest::test_runner::{Config, RngSeed};

/// `default` cases from the fixed `seed`, so that `cargo test` is
/// reproducible; PROPTEST_CASES and PROPTEST_RNG_SEED override both.
pub fn cases(default: u32, seed: u64) -> Config {
    let mut c = Config::default();
    c.cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default);
    c.max_global_rejects = c.max_global_rejects.max(c.cases / 4);
    if std::env::var("PROPTEST_RNG_SEED").is_err() {
        c.rng_seed = RngSeed::Fixed(seed);
    }
    c
}

pub type V = [f64; 3];

pub fn add(a: &V, b: &V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub fn sub(a: &V, b: &V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn scale(a: &V, s: f64) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub fn dot(a: &V, b: &V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub fn norm(a: &V) -> f64 {
    dot(a, a).sqrt()
}
/// a + t (b − a).
pub fn lerp(a: &V, b: &V, t: f64) -> V {
    [
        a[0] + t * (b[0] - a[0]),
        a[1] + t * (b[1] - a[1]),
        a[2] + t * (b[2] - a[2]),
    ]
}
pub fn cross(a: &V, b: &V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
