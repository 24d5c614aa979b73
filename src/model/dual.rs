//! Forward-mode dual numbers for exact directional derivatives of the element forces.
//!
//! A [`Dual`] `v + d ε` (with `ε^2 = 0`) carries a value and its derivative along one direction.
//! Evaluating a force routine written over [`Real`] with the positions `x + ε w` gives the force
//! and its exact directional derivative `dF/dx · w` (no truncation error, round-off only), which is
//! what the Jacobian-vector products of the Newton–Krylov solvers need (`K w`, `K = dF/dx`), and,
//! one direction per local coordinate, the element stiffness matrices of the preconditioner.
//!
//! The routines generic over [`Real`] are instantiated with `f64` as well; tests compare that
//! instantiation with the hand-written `f64` kernels (`material.rs`, `bending.rs`).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The arithmetic the generic element routines need.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// A constant.
    fn cst(v: f64) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// The value part.
    fn val(self) -> f64;
    /// `self * s` for a plain number.
    #[inline]
    fn scale(self, s: f64) -> Self {
        self * Self::cst(s)
    }
}

impl Real for f64 {
    #[inline]
    fn cst(v: f64) -> f64 {
        v
    }
    #[inline]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline]
    fn val(self) -> f64 {
        self
    }
    #[inline]
    fn scale(self, s: f64) -> f64 {
        self * s
    }
}

/// `v + d ε`, `ε^2 = 0`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Dual {
    pub v: f64,
    pub d: f64,
}

impl Dual {
    #[inline]
    pub fn new(v: f64, d: f64) -> Dual {
        Dual { v, d }
    }
}

impl Add for Dual {
    type Output = Dual;
    #[inline]
    fn add(self, o: Dual) -> Dual {
        Dual { v: self.v + o.v, d: self.d + o.d }
    }
}
impl Sub for Dual {
    type Output = Dual;
    #[inline]
    fn sub(self, o: Dual) -> Dual {
        Dual { v: self.v - o.v, d: self.d - o.d }
    }
}
impl Mul for Dual {
    type Output = Dual;
    #[inline]
    fn mul(self, o: Dual) -> Dual {
        Dual { v: self.v * o.v, d: self.d * o.v + self.v * o.d }
    }
}
impl Div for Dual {
    type Output = Dual;
    #[inline]
    fn div(self, o: Dual) -> Dual {
        let q = self.v / o.v;
        Dual { v: q, d: (self.d - q * o.d) / o.v }
    }
}
impl Neg for Dual {
    type Output = Dual;
    #[inline]
    fn neg(self) -> Dual {
        Dual { v: -self.v, d: -self.d }
    }
}

impl Real for Dual {
    #[inline]
    fn cst(v: f64) -> Dual {
        Dual { v, d: 0.0 }
    }
    #[inline]
    fn sqrt(self) -> Dual {
        let s = self.v.sqrt();
        Dual { v: s, d: if s > 0.0 { 0.5 * self.d / s } else { 0.0 } }
    }
    #[inline]
    fn val(self) -> f64 {
        self.v
    }
    #[inline]
    fn scale(self, s: f64) -> Dual {
        Dual { v: self.v * s, d: self.d * s }
    }
}

/// A 3-vector over [`Real`].
pub type V3<S> = [S; 3];

#[inline]
pub fn vsub<S: Real>(a: V3<S>, b: V3<S>) -> V3<S> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn vdot<S: Real>(a: V3<S>, b: V3<S>) -> S {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn vcross<S: Real>(a: V3<S>, b: V3<S>) -> V3<S> {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
/// `a u + b v`.
#[inline]
pub fn vaxpy2<S: Real>(a: S, u: V3<S>, b: S, v: V3<S>) -> V3<S> {
    [a * u[0] + b * v[0], a * u[1] + b * v[1], a * u[2] + b * v[2]]
}
/// Seed `x + ε w`.
#[inline]
pub fn seed(x: [f64; 3], w: [f64; 3]) -> V3<Dual> {
    [Dual::new(x[0], w[0]), Dual::new(x[1], w[1]), Dual::new(x[2], w[2])]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_of_a_rational_expression_match_differences() {
        // f(t) = sqrt(1 + t^2) / (2 + t) - t^3
        let f = |t: Dual| (Dual::cst(1.0) + t * t).sqrt() / (Dual::cst(2.0) + t) - t * t * t;
        let t0 = 0.7;
        let d = f(Dual::new(t0, 1.0)).d;
        let g = |t: f64| (1.0 + t * t).sqrt() / (2.0 + t) - t * t * t;
        let h = 1e-5;
        let fd = (g(t0 + h) - g(t0 - h)) / (2.0 * h);
        assert!((d - fd).abs() < 1e-9, "{d} vs {fd}");
        assert_eq!(f(Dual::new(t0, 1.0)).v, g(t0));
    }
}
