//! Criterion benchmarks of the closed-form kernel: `cargo bench --bench kernel`.
//!
//! * `value/{1,1000,20000}` and `gradient/{1,1000,20000}`: `batch::field` and
//!   `batch::field_gradient` for a 7-link robot-like chain and N points spread
//!   over its workspace (the scene of benches/conftest.py). Throughput is in
//!   link-points, so criterion's "thrpt" reads as link-points per second
//!   (ns per link-point = 1e3 / Melem/s). Batches of ≥ 2^15 link-points run on
//!   the global rayon pool; `…/20000-1thread` pins one thread.
//! * `regime/…`: `link_integrals` (f64 and Dual3) for 1024 points in one
//!   regime each, to see where the time goes: near the link (h = 1e-3 L),
//!   at moderate distance, in the far-field series (> 8 L), a link at rest,
//!   a velocity vanishing inside the link, a zero-length link.
//! * `setup/…`: building 7 `Link`s, with and without the far-field speed
//!   moments (computed on first far-field use of each link), and the whole
//!   single call (7 links + 1 point) the Python API makes.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use dangerfield::batch;
use dangerfield::kernel::{link_integrals, Link, Params};
use dangerfield::real::Dual3;

/// Joint positions of a 7-link arm (metres) and a rigid-ish motion: the base
/// turns about ω₁, the forearm (joints ≥ 3) also about ω₂ through joint 3.
/// Same numbers as `ROBOT_JOINTS` / `robot_velocities` in benches/conftest.py.
const JOINTS: [[f64; 3]; 8] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.333],
    [0.0, 0.1, 0.55],
    [0.15, 0.1, 0.75],
    [0.35, 0.05, 0.8],
    [0.5, 0.0, 0.7],
    [0.6, -0.05, 0.6],
    [0.65, -0.05, 0.5],
];
const OMEGA1: [f64; 3] = [0.2, -0.3, 1.0];
const OMEGA2: [f64; 3] = [0.5, 0.8, -0.2];

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn joint_velocities() -> Vec<[f64; 3]> {
    JOINTS
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut v = cross(&OMEGA1, p);
            if i >= 3 {
                let q = [
                    p[0] - JOINTS[3][0],
                    p[1] - JOINTS[3][1],
                    p[2] - JOINTS[3][2],
                ];
                let u = cross(&OMEGA2, &q);
                v = [v[0] + u[0], v[1] + u[1], v[2] + u[2]];
            }
            v
        })
        .collect()
}

fn robot() -> Vec<Link> {
    let v = joint_velocities();
    (0..7)
        .map(|i| Link::new(JOINTS[i], v[i], JOINTS[i + 1], v[i + 1]))
        .collect()
}

/// Deterministic points uniform in the box [-0.8, 1.2] × [-1, 1] × [-0.2, 1.5].
fn workspace_points(n: usize) -> Vec<[f64; 3]> {
    let mut s: u64 = 0x2545_F491_4F6C_DD1D;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| [-0.8 + 2.0 * rnd(), -1.0 + 2.0 * rnd(), -0.2 + 1.7 * rnd()])
        .collect()
}

fn batches(c: &mut Criterion) {
    let links = robot();
    let p = Params {
        k1: 1.0,
        k2: 1.0,
        gamma: 1.0,
        length_weighted: false,
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    for (name, grad) in [("value", false), ("gradient", true)] {
        let mut g = c.benchmark_group(name);
        for &n in &[1usize, 1000, 20_000] {
            let pts = workspace_points(n);
            let mut out_v = vec![0.0; n];
            let mut out_g = vec![(0.0, [0.0; 3]); n];
            g.throughput(Throughput::Elements((n * links.len()) as u64));
            let mut run = || {
                if grad {
                    batch::field_gradient(black_box(&pts), &links, &p, &mut out_g);
                } else {
                    batch::field(black_box(&pts), &links, &p, &mut out_v);
                }
            };
            g.bench_function(BenchmarkId::from_parameter(n), |b| b.iter(&mut run));
            if n == 20_000 {
                g.bench_function(BenchmarkId::from_parameter("20000-1thread"), |b| {
                    b.iter(|| one.install(&mut run))
                });
            }
        }
        g.finish();
    }
}

/// (name, link, points) for one regime each.
fn regimes() -> Vec<(&'static str, Link, Vec<[f64; 3]>)> {
    let n = 1024;
    let ring = |center: [f64; 3], radius: f64| -> Vec<[f64; 3]> {
        (0..n)
            .map(|i| {
                let t = i as f64 / n as f64;
                let a = 2.0 * std::f64::consts::PI * t * 7.0;
                // along the link (x) inside it, around it in (y, z)
                [
                    center[0] + 0.8 * (t - 0.5),
                    center[1] + radius * a.cos(),
                    center[2] + radius * a.sin(),
                ]
            })
            .collect()
    };
    let moving = Link::new([0.0; 3], [0.0, 0.3, 0.1], [1.0, 0.0, 0.0], [0.2, 0.9, -0.4]);
    let rest = Link::new([0.0; 3], [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3]);
    let through_zero = Link::new([0.0; 3], [0.0, 0.5, 0.0], [1.0, 0.0, 0.0], [0.0, -0.5, 0.0]);
    let point = Link::new(
        [0.5, 0.0, 0.0],
        [0.0, 0.3, 0.1],
        [0.5, 0.0, 0.0],
        [0.2, 0.9, -0.4],
    );
    let c = [0.5, 0.0, 0.0];
    vec![
        ("near (h=1e-3 L)", moving.clone(), ring(c, 1e-3)),
        ("mid (h=0.5 L)", moving.clone(), ring(c, 0.5)),
        ("far series (h=10 L)", moving.clone(), ring(c, 10.0)),
        ("at rest", rest, ring(c, 0.5)),
        ("speed through 0", through_zero, ring(c, 0.5)),
        ("zero-length", point, ring(c, 0.5)),
    ]
}

fn per_regime(c: &mut Criterion) {
    let mut g = c.benchmark_group("regime");
    for (name, link, pts) in regimes() {
        g.throughput(Throughput::Elements(pts.len() as u64));
        g.bench_function(BenchmarkId::new("f64", name), |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for r in &pts {
                    let [a, b, c] = link_integrals::<f64>(black_box(&link), r);
                    acc += a + b + c;
                }
                acc
            })
        });
        g.bench_function(BenchmarkId::new("dual3", name), |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for r in &pts {
                    let [a, b, c] = link_integrals::<Dual3>(black_box(&link), r);
                    acc += a.v + b.g[0] + c.g[1];
                }
                acc
            })
        });
    }
    g.finish();
}

fn setup(c: &mut Criterion) {
    let v = joint_velocities();
    let p = Params::default();
    let far = [[3.0, 3.0, 3.0]];
    let near = [[0.3, 0.2, 0.5]];
    let mut g = c.benchmark_group("setup");
    let build = || -> Vec<Link> {
        (0..7)
            .map(|i| Link::new(black_box(JOINTS[i]), v[i], JOINTS[i + 1], v[i + 1]))
            .collect()
    };
    g.bench_function("7 Link::new", |b| b.iter(build));
    let rows: Vec<[[f64; 3]; 4]> = (0..7)
        .map(|i| [JOINTS[i], v[i], JOINTS[i + 1], v[i + 1]])
        .collect();
    g.bench_function("7 links in lanes (batch::links)", |b| {
        b.iter(|| batch::links(black_box(&rows)))
    });
    g.bench_function("7 links in lanes + 1 near point", |b| {
        b.iter(|| {
            let mut out = [0.0];
            batch::field(&near, &batch::links(black_box(&rows)), &p, &mut out);
            out[0]
        })
    });
    g.bench_function("7 Link::new + 1 near point", |b| {
        b.iter(|| {
            let mut out = [0.0];
            batch::field(&near, &build(), &p, &mut out);
            out[0]
        })
    });
    g.bench_function("7 Link::new + 1 far point (moments)", |b| {
        b.iter(|| {
            let mut out = [0.0];
            batch::field(&far, &build(), &p, &mut out);
            out[0]
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(40);
    targets = batches, per_regime, setup
}
criterion_main!(benches);
