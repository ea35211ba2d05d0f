//! The field for a batch of robot states (eq. 9 for K chains at once).
//!
//! Planners, MPC and trajectory checks evaluate the field of many states of
//! one robot (K states of an L-link chain) at a few points each. A state
//! batch holds the K·L link rows (r_a, v_a, r_b, v_b), state after state,
//! and either N points shared by every state or N points per state.
//!
//! The values of up to eight consecutive states are evaluated together
//! ([`batch::field_of_states`]): with fewer than eight points a state, one
//! state per vector lane, link by link, so that a block of lanes holds one
//! link of the robot (where one state's links in lanes would mix the base
//! link, at rest at one end, with the others, and near links with far
//! ones); with more, state by state as a single call does. The gradient and
//! the danger vector are evaluated state by state ([`batch::field_gradient`]
//! and [`batch::danger_vector`] over [`batch::links`]). Either way a state's
//! result has the bits of a separate call for it. States go to threads in
//! fixed groups, and a state's result does not depend on its group or
//! thread: the whole batch is bit-identical whatever the thread count.

use rayon::prelude::*;

use crate::batch;
use crate::kernel::Params;

/// One link's (r_a, v_a, r_b, v_b).
pub type LinkRow = [[f64; 3]; 4];

/// States per task: a state's work is small (a planner's few points against
/// a robot's few links, well under a microsecond), so a task takes many.
const STATES_PER_TASK: usize = 64;
// A task's states split into whole groups of states in lanes.
const _: () = assert!(STATES_PER_TASK.is_multiple_of(batch::STATES_IN_LANES));
/// Below this many point-link pairs in the whole batch, the calling thread
/// does it alone (threading costs more than it saves; the same threshold as
/// `batch`'s point batches).
const PARALLEL_WORK: usize = 1 << 15;

/// The points of a state batch.
#[derive(Clone, Copy, Debug)]
pub enum StatePoints<'a> {
    /// The same points for every state.
    Shared(&'a [[f64; 3]]),
    /// `n` points per state, state after state: state k's are
    /// `points[k * n..(k + 1) * n]`.
    PerState { points: &'a [[f64; 3]], n: usize },
}

/// K states of an L-link chain and their points.
#[derive(Clone, Copy, Debug)]
pub struct States<'a> {
    /// K.
    pub states: usize,
    /// L.
    pub links: usize,
    /// K·L rows, state after state: state k's links are
    /// `rows[k * links..(k + 1) * links]`.
    pub rows: &'a [LinkRow],
    pub points: StatePoints<'a>,
}

/// A state batch whose arrays do not fit its K and L.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StatesError(pub String);

impl std::fmt::Display for StatesError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for StatesError {}

impl<'a> States<'a> {
    /// N, the points per state.
    pub fn points_per_state(&self) -> usize {
        match self.points {
            StatePoints::Shared(p) => p.len(),
            StatePoints::PerState { n, .. } => n,
        }
    }

    /// K·N, the length of a result.
    pub fn len(&self) -> usize {
        self.states * self.points_per_state()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the arrays hold K·L rows and N or K·N points.
    pub fn check(&self) -> Result<(), StatesError> {
        if self.rows.len() != self.states * self.links {
            return Err(StatesError(format!(
                "{} states of {} links need {} link rows, got {}",
                self.states,
                self.links,
                self.states * self.links,
                self.rows.len()
            )));
        }
        if let StatePoints::PerState { points, n } = self.points {
            if points.len() != self.states * n {
                return Err(StatesError(format!(
                    "{} states of {n} points need {} points, got {}",
                    self.states,
                    self.states * n,
                    points.len()
                )));
            }
        }
        Ok(())
    }

    /// State k's link rows and points.
    #[cfg(test)]
    fn state(&self, k: usize) -> (&'a [LinkRow], &'a [[f64; 3]]) {
        let (rows, points, _) = self.group(k, 1);
        (rows, points)
    }

    /// The link rows and points of the g states from state k on, and
    /// whether the points are shared (else each state's n in turn).
    #[inline]
    fn group(&self, k: usize, g: usize) -> (&'a [LinkRow], &'a [[f64; 3]], bool) {
        let rows = &self.rows[k * self.links..(k + g) * self.links];
        match self.points {
            StatePoints::Shared(p) => (rows, p, true),
            StatePoints::PerState { points, n } => (rows, &points[k * n..(k + g) * n], false),
        }
    }

    /// Runs `f(rows, points, shared, out)` for every group of up to `g`
    /// consecutive states (see `group`), `out` being the group's entries of
    /// `out` (K·N, state after state). Groups are cut from fixed tasks of
    /// `STATES_PER_TASK` states, so a state's group does not depend on the
    /// thread count.
    fn each<O: Send>(
        &self,
        out: &mut [O],
        g: usize,
        f: impl Fn(&[LinkRow], &[[f64; 3]], bool, &mut [O]) + Sync + Send,
    ) -> Result<(), StatesError> {
        self.check()?;
        let n = self.points_per_state();
        if out.len() != self.len() {
            return Err(StatesError(format!(
                "the result of {} states of {n} points needs {} entries, got {}",
                self.states,
                self.len(),
                out.len()
            )));
        }
        if n == 0 {
            return Ok(());
        }
        let task = |first: usize, out: &mut [O]| {
            for (i, o) in out.chunks_mut(n * g).enumerate() {
                let (rows, points, shared) = self.group(first + i * g, o.len() / n);
                f(rows, points, shared, o);
            }
        };
        let work = self.len().saturating_mul(self.links.max(1));
        if work < PARALLEL_WORK {
            task(0, out);
        } else {
            out.par_chunks_mut(n * STATES_PER_TASK)
                .enumerate()
                .for_each(|(t, o)| task(t * STATES_PER_TASK, o));
        }
        Ok(())
    }
}

/// The field of every state at its points, (K·N) state after state.
pub fn field(s: &States, p: &Params, out: &mut [f64]) -> Result<(), StatesError> {
    let n = s.points_per_state();
    s.each(out, batch::STATES_IN_LANES, |rows, points, shared, o| {
        batch::field_of_states(o.len() / n, rows, points, shared, p, o)
    })
}

/// The field and its gradient, as [`batch::field_gradient`] gives them for
/// each state.
pub fn field_gradient(
    s: &States,
    p: &Params,
    out: &mut [(f64, [f64; 3])],
) -> Result<(), StatesError> {
    s.each(out, 1, |rows, points, _, o| {
        batch::field_gradient(points, &batch::links(rows), p, o)
    })
}

/// The danger vector of eq. (10), as [`batch::danger_vector`] gives it for
/// each state.
pub fn danger_vector(s: &States, p: &Params, out: &mut [[f64; 3]]) -> Result<(), StatesError> {
    s.each(out, 1, |rows, points, _, o| {
        batch::danger_vector(points, &batch::links(rows), p, o)
    })
}

/// The field split into its static part (the k1 term) and kinetic part (the
/// k2 terms): each the field with the other weight zero. At a point on a
/// link the static part is +inf and the kinetic part 0 (the split of an
/// infinite danger is undefined), as in the single-state `field_parts`.
pub fn field_parts(
    s: &States,
    p: &Params,
    static_part: &mut [f64],
    kinetic_part: &mut [f64],
) -> Result<(), StatesError> {
    let still = Params { k2: 0.0, ..*p };
    let moving = Params { k1: 0.0, ..*p };
    field(s, &still, static_part)?;
    field(s, &moving, kinetic_part)?;
    for (sv, kv) in static_part.iter().zip(kinetic_part.iter_mut()) {
        if *sv == f64::INFINITY {
            *kv = 0.0;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> Params {
        Params {
            k1: 1.3,
            k2: 0.7,
            gamma: 1.5,
            length_weighted: false,
        }
    }

    /// A small deterministic generator (splitmix64), so that the tests need
    /// no crate beyond the kernel's.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
        fn v3(&mut self, s: f64) -> [f64; 3] {
            [s * self.next(), s * self.next(), s * self.next()]
        }
    }

    /// K states of a chain of L links (consecutive links share their ends)
    /// and N points per state.
    fn batch(k: usize, l: usize, n: usize, seed: u64) -> (Vec<LinkRow>, Vec<[f64; 3]>) {
        let mut rng = Rng(seed);
        let mut rows = Vec::with_capacity(k * l);
        for _ in 0..k {
            let mut r = rng.v3(0.5);
            let mut v = rng.v3(1.0);
            for _ in 0..l {
                let (r1, v1) = (rng.v3(0.4), rng.v3(1.0));
                let rb = [r[0] + r1[0], r[1] + r1[1], r[2] + r1[2]];
                rows.push([r, v, rb, v1]);
                (r, v) = (rb, v1);
            }
        }
        let points = (0..k * n).map(|_| rng.v3(1.5)).collect();
        (rows, points)
    }

    fn bits(x: f64) -> u64 {
        x.to_bits()
    }

    /// Every state's values, gradients and danger vectors have the bits of
    /// the single-state functions on its own rows and points, for shared and
    /// per-state points, serial and threaded batches, one or two threads.
    #[test]
    fn each_state_has_the_bits_of_its_own_call() {
        let p = params();
        // (K, L, N): a planner's motion, a big batch over the threading
        // threshold, one link, and the link-lane path (N < 4, L >= 4).
        for (k, l, n) in [(9, 7, 3), (700, 7, 7), (5, 1, 6), (200, 6, 2), (3, 0, 2)] {
            let (rows, points) = batch(k, l, n, (k * 31 + l * 7 + n) as u64);
            for shared in [false, true] {
                let pts = if shared {
                    StatePoints::Shared(&points[..n])
                } else {
                    StatePoints::PerState { points: &points, n }
                };
                let s = States {
                    states: k,
                    links: l,
                    rows: &rows,
                    points: pts,
                };
                for threads in [1, 2] {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let (mut v, mut g, mut d) = (
                        vec![0.0; k * n],
                        vec![(0.0, [0.0; 3]); k * n],
                        vec![[0.0; 3]; k * n],
                    );
                    let (mut sp, mut kp) = (vec![0.0; k * n], vec![0.0; k * n]);
                    pool.install(|| {
                        field(&s, &p, &mut v).unwrap();
                        field_gradient(&s, &p, &mut g).unwrap();
                        danger_vector(&s, &p, &mut d).unwrap();
                        field_parts(&s, &p, &mut sp, &mut kp).unwrap();
                    });
                    for st in 0..k {
                        let (r, x) = s.state(st);
                        let mut v1 = vec![0.0; n];
                        batch::field_from_rows(x, r, &p, &mut v1);
                        let links = batch::links(r);
                        let mut g1 = vec![(0.0, [0.0; 3]); n];
                        batch::field_gradient(x, &links, &p, &mut g1);
                        let mut d1 = vec![[0.0; 3]; n];
                        batch::danger_vector(x, &links, &p, &mut d1);
                        let mut s1 = vec![0.0; n];
                        batch::field_from_rows(x, r, &Params { k2: 0.0, ..p }, &mut s1);
                        for i in 0..n {
                            let j = st * n + i;
                            assert_eq!(bits(v[j]), bits(v1[i]), "value {st} {i}");
                            assert_eq!(bits(g[j].0), bits(g1[i].0));
                            assert_eq!(g[j].1.map(bits), g1[i].1.map(bits), "gradient {st} {i}");
                            assert_eq!(d[j].map(bits), d1[i].map(bits), "danger vector");
                            assert_eq!(bits(sp[j]), bits(s1[i]), "static part");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_parts_add_up_and_a_point_on_a_link_is_infinite() {
        let p = params();
        let (rows, mut points) = batch(4, 3, 2, 11);
        // State 2's second point at its first link's first end.
        points[2 * 2 + 1] = rows[2 * 3][0];
        let s = States {
            states: 4,
            links: 3,
            rows: &rows,
            points: StatePoints::PerState {
                points: &points,
                n: 2,
            },
        };
        let (mut v, mut sp, mut kp) = (vec![0.0; 8], vec![0.0; 8], vec![0.0; 8]);
        field(&s, &p, &mut v).unwrap();
        field_parts(&s, &p, &mut sp, &mut kp).unwrap();
        for j in 0..8 {
            if j == 5 {
                assert_eq!(v[j], f64::INFINITY);
                assert_eq!((sp[j], kp[j]), (f64::INFINITY, 0.0));
                continue;
            }
            assert!(v[j].is_finite());
            assert!((sp[j] + kp[j] - v[j]).abs() <= 1e-13 * v[j].abs());
        }
    }

    #[test]
    fn arrays_that_do_not_fit_are_errors() {
        let p = params();
        let (rows, points) = batch(3, 2, 2, 5);
        let mut out = vec![0.0; 6];
        let mut s = States {
            states: 3,
            links: 2,
            rows: &rows[..5],
            points: StatePoints::PerState {
                points: &points,
                n: 2,
            },
        };
        let e = field(&s, &p, &mut out).unwrap_err();
        assert!(e.0.contains("need 6 link rows, got 5"), "{e}");
        s.rows = &rows;
        s.points = StatePoints::PerState {
            points: &points[..5],
            n: 2,
        };
        assert!(field(&s, &p, &mut out).unwrap_err().0.contains("got 5"));
        s.points = StatePoints::Shared(&points[..2]);
        let e = field(&s, &p, &mut out[..4]).unwrap_err();
        assert!(e.0.contains("needs 6 entries, got 4"), "{e}");
        field(&s, &p, &mut out).unwrap();
        // No states, or no points: nothing to do.
        s.states = 0;
        s.rows = &[];
        field(&s, &p, &mut []).unwrap();
    }
}
