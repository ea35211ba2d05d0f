//! A 7-link chain, its danger field and gradient at a few points.
//!
//!     cargo run --release --example chain

use dangerfield::api::{Field, MovingSegment};
use dangerfield::{Params, Point3, Vector3};

fn main() {
    // Joint positions of a robot-like chain, the base turning about w1 and
    // the forearm (from the fourth joint on) also about w2.
    let joints = [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.333],
        [0.0, 0.1, 0.55],
        [0.15, 0.1, 0.75],
        [0.35, 0.05, 0.8],
        [0.5, 0.0, 0.7],
        [0.6, -0.05, 0.6],
        [0.65, -0.05, 0.5],
    ]
    .map(|[x, y, z]| Point3::new(x, y, z));
    let (w1, w2) = (Vector3::new(0.2, -0.3, 1.0), Vector3::new(0.5, 0.8, -0.2));
    let velocity = |i: usize| {
        let mut v = w1.cross(&joints[i].coords);
        if i >= 3 {
            v += w2.cross(&(joints[i] - joints[3]));
        }
        v
    };
    let links: Vec<MovingSegment> = (0..7)
        .map(|k| MovingSegment {
            a: joints[k],
            va: velocity(k),
            b: joints[k + 1],
            vb: velocity(k + 1),
        })
        .collect();
    let field = Field::new(
        &links,
        Params {
            k1: 1.0,
            k2: 1.0,
            gamma: 1.0,
            length_weighted: false,
        },
    );

    println!("{:>24} {:>12} {:>36}", "point [m]", "CDF", "gradient [1/m]");
    for p in [
        Point3::new(0.4, -0.3, 0.6),
        Point3::new(0.2, 0.3, 0.9),
        Point3::new(0.7, 0.0, 0.55),
        Point3::new(1.5, 1.5, 1.5),
    ] {
        let (value, g) = field.gradient(&p);
        let (s, k) = field.parts(&p);
        println!(
            "({:5.2}, {:5.2}, {:5.2}) {:12.6} ({:10.4}, {:10.4}, {:10.4})  static {s:.4}, kinetic {k:.4}",
            p.x, p.y, p.z, value, g.x, g.y, g.z
        );
        assert!(value.is_finite() && value > 0.0);
    }
}
