//! Number types the closed forms are written over.
//!
//! The kernel is generic over [`Real`] so that one copy of each closed form
//! yields both the value (`f64`) and the exact gradient with respect to the
//! field point ([`Dual3`], forward-mode differentiation). Geometry that needs
//! more than double precision is computed once in `f64`/double-double and seeded
//! into the generic code with its analytic derivative.

use std::ops::{Add, Div, Mul, Neg, Sub};

pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    fn cst(v: f64) -> Self;
    fn val(self) -> f64;
    fn sqrt(self) -> Self;
    fn ln(self) -> Self;
    fn ln_1p(self) -> Self;
    fn atan2(self, x: Self) -> Self;
    fn abs(self) -> Self {
        if self.val() < 0.0 {
            -self
        } else {
            self
        }
    }
    fn max0(self) -> Self {
        if self.val() > 0.0 {
            self
        } else {
            Self::cst(0.0)
        }
    }
    fn recip(self) -> Self {
        Self::cst(1.0) / self
    }
}

impl Real for f64 {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn val(self) -> f64 {
        self
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn ln(self) -> Self {
        f64::ln(self)
    }
    #[inline(always)]
    fn ln_1p(self) -> Self {
        f64::ln_1p(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
}

/// A value with its gradient with respect to the three coordinates of the field
/// point: forward-mode automatic differentiation of the closed forms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual3 {
    pub v: f64,
    pub g: [f64; 3],
}

impl Dual3 {
    #[inline(always)]
    pub fn new(v: f64, g: [f64; 3]) -> Self {
        Dual3 { v, g }
    }
    #[inline(always)]
    fn chain(self, v: f64, d: f64) -> Self {
        Dual3 {
            v,
            g: [self.g[0] * d, self.g[1] * d, self.g[2] * d],
        }
    }
}

impl Add for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Dual3 {
            v: self.v + o.v,
            g: [self.g[0] + o.g[0], self.g[1] + o.g[1], self.g[2] + o.g[2]],
        }
    }
}
impl Sub for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Dual3 {
            v: self.v - o.v,
            g: [self.g[0] - o.g[0], self.g[1] - o.g[1], self.g[2] - o.g[2]],
        }
    }
}
impl Mul for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Dual3 {
            v: self.v * o.v,
            g: [
                self.g[0] * o.v + self.v * o.g[0],
                self.g[1] * o.v + self.v * o.g[1],
                self.g[2] * o.v + self.v * o.g[2],
            ],
        }
    }
}
impl Div for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let q = self.v / o.v;
        let inv = 1.0 / o.v;
        Dual3 {
            v: q,
            g: [
                (self.g[0] - q * o.g[0]) * inv,
                (self.g[1] - q * o.g[1]) * inv,
                (self.g[2] - q * o.g[2]) * inv,
            ],
        }
    }
}
impl Neg for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Dual3 {
            v: -self.v,
            g: [-self.g[0], -self.g[1], -self.g[2]],
        }
    }
}
impl Add<f64> for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: f64) -> Self {
        Dual3 {
            v: self.v + o,
            g: self.g,
        }
    }
}
impl Sub<f64> for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: f64) -> Self {
        Dual3 {
            v: self.v - o,
            g: self.g,
        }
    }
}
impl Mul<f64> for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        self.chain(self.v * o, o)
    }
}
impl Div<f64> for Dual3 {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: f64) -> Self {
        self.chain(self.v / o, 1.0 / o)
    }
}

impl Real for Dual3 {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        Dual3 { v, g: [0.0; 3] }
    }
    #[inline(always)]
    fn val(self) -> f64 {
        self.v
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, 0.5 / s)
    }
    #[inline(always)]
    fn ln(self) -> Self {
        self.chain(self.v.ln(), 1.0 / self.v)
    }
    #[inline(always)]
    fn ln_1p(self) -> Self {
        self.chain(self.v.ln_1p(), 1.0 / (1.0 + self.v))
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // d atan2(y, x) = (x dy − y dx) / (x² + y²)
        let r2 = x.v * x.v + self.v * self.v;
        let (a, b) = (x.v / r2, -self.v / r2);
        Dual3 {
            v: self.v.atan2(x.v),
            g: [
                a * self.g[0] + b * x.g[0],
                a * self.g[1] + b * x.g[1],
                a * self.g[2] + b * x.g[2],
            ],
        }
    }
}
