//! A value in every lane, `F<L>` (f64) and `M<L>` (a mask), with the operations the lane
//! kernel uses. Each is a loop over the lanes doing the scalar operation: inlined into the
//! kernel (compiled for AVX-512 or AVX2) and kept in registers, the compiler's
//! superword-level vectoriser turns each into one vector instruction. The scalar semantics
//! are kept exactly: `a * b + c` stays a multiply then an add (Rust never fuses them),
//! comparisons are IEEE's, `max` is `f64::max`, `signum` is `f64::signum`.

// Lane loops index several arrays with one lane number: the form the vectoriser reads.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, Div, Mul, Neg, Sub};

/// An f64 in each of `L` lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct F<const L: usize>(pub(crate) [f64; L]);

/// A mask: one bool per lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct M<const L: usize>(pub(crate) [bool; L]);

macro_rules! binary {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const L: usize> $tr for F<L> {
            type Output = F<L>;
            #[inline(always)]
            fn $f(self, o: F<L>) -> F<L> {
                let mut r = [0.0; L];
                for l in 0..L {
                    r[l] = self.0[l] $op o.0[l];
                }
                F(r)
            }
        }
        impl<const L: usize> $tr<f64> for F<L> {
            type Output = F<L>;
            #[inline(always)]
            fn $f(self, o: f64) -> F<L> {
                let mut r = [0.0; L];
                for l in 0..L {
                    r[l] = self.0[l] $op o;
                }
                F(r)
            }
        }
        impl<const L: usize> $tr<F<L>> for f64 {
            type Output = F<L>;
            #[inline(always)]
            fn $f(self, o: F<L>) -> F<L> {
                let mut r = [0.0; L];
                for l in 0..L {
                    r[l] = self $op o.0[l];
                }
                F(r)
            }
        }
    };
}

binary!(Add, add, +);
binary!(Sub, sub, -);
binary!(Mul, mul, *);
binary!(Div, div, /);

impl<const L: usize> Neg for F<L> {
    type Output = F<L>;
    #[inline(always)]
    fn neg(self) -> F<L> {
        self.map(|x| -x)
    }
}

macro_rules! compare {
    ($name:ident, $op:tt) => {
        #[inline(always)]
        pub(crate) fn $name(self, o: F<L>) -> M<L> {
            let mut r = [false; L];
            for l in 0..L {
                r[l] = self.0[l] $op o.0[l];
            }
            M(r)
        }
    };
}

impl<const L: usize> F<L> {
    /// `x` in every lane.
    #[inline(always)]
    pub(crate) fn splat(x: f64) -> Self {
        F([x; L])
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut r = [0.0; L];
        for l in 0..L {
            r[l] = f(self.0[l]);
        }
        F(r)
    }

    /// `f(a, b)` lane by lane.
    #[inline(always)]
    pub(crate) fn zip(a: F<L>, b: F<L>, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut r = [0.0; L];
        for l in 0..L {
            r[l] = f(a.0[l], b.0[l]);
        }
        F(r)
    }

    #[inline(always)]
    pub(crate) fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    #[inline(always)]
    pub(crate) fn abs(self) -> Self {
        self.map(f64::abs)
    }

    #[inline(always)]
    pub(crate) fn signum(self) -> Self {
        self.map(f64::signum)
    }

    /// `f64::max(self, 0.0)` in every lane.
    #[inline(always)]
    pub(crate) fn max0(self) -> Self {
        self.map(|x| x.max(0.0))
    }

    compare!(gt, >);
    compare!(ge, >=);
    compare!(le, <=);
    compare!(eq, ==);
}

impl<const L: usize> M<L> {
    /// `a` where set, `b` elsewhere.
    #[inline(always)]
    pub(crate) fn select(self, a: F<L>, b: F<L>) -> F<L> {
        let mut r = [0.0; L];
        for l in 0..L {
            r[l] = if self.0[l] { a.0[l] } else { b.0[l] };
        }
        F(r)
    }

    #[inline(always)]
    pub(crate) fn not(self) -> M<L> {
        let mut r = [false; L];
        for l in 0..L {
            r[l] = !self.0[l];
        }
        M(r)
    }

    #[inline(always)]
    pub(crate) fn any(self) -> bool {
        let mut a = false;
        for l in 0..L {
            a |= self.0[l];
        }
        a
    }
}
