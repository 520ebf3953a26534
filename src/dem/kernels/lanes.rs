//! The number type the engine's arithmetic is written for: one `f64`, or four in an AVX
//! register (`avx::F64x4`). The contact law, the minimum image and the wrap are written once,
//! generic over it, so the scalar and the vector paths evaluate the same expressions; every
//! operation is one IEEE operation in both (no fused multiply-add), and a select stands where
//! scalar code would branch, so the two give the same bits.

use std::ops::{Add, Div, Mul, Neg, Sub};

pub trait Lanes:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// One comparison result per lane.
    type Mask: Copy;

    fn splat(x: f64) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    /// The sign flipped (exactly: −0 for +0).
    fn flip(self) -> Self;
    /// `f64::max(self, o)` for an `o` that is never NaN.
    fn max(self, o: Self) -> Self;
    /// `f64::min(self, o)` for operands that are never NaN.
    fn min(self, o: Self) -> Self;
    fn gt(self, o: Self) -> Self::Mask;
    fn ge(self, o: Self) -> Self::Mask;
    fn lt(self, o: Self) -> Self::Mask;
    /// `self != o`: true where either is NaN.
    fn ne(self, o: Self) -> Self::Mask;
    /// Not `self <= o`: true where either is NaN.
    fn not_le(self, o: Self) -> Self::Mask;
    /// NaN or ±∞.
    fn not_finite(self) -> Self::Mask;
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `yes` where `m`, else `no`.
    fn select(m: Self::Mask, yes: Self, no: Self) -> Self;
    /// `x` where `m`, else +0 (one AND where the lanes are a register).
    fn keep(m: Self::Mask, x: Self) -> Self;
    fn any(m: Self::Mask) -> bool;
}

impl Lanes for f64 {
    type Mask = bool;

    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    #[inline(always)]
    fn flip(self) -> f64 {
        self.neg()
    }
    #[inline(always)]
    fn max(self, o: f64) -> f64 {
        f64::max(self, o)
    }
    #[inline(always)]
    fn min(self, o: f64) -> f64 {
        f64::min(self, o)
    }
    #[inline(always)]
    fn gt(self, o: f64) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: f64) -> bool {
        self >= o
    }
    #[inline(always)]
    fn lt(self, o: f64) -> bool {
        self < o
    }
    #[inline(always)]
    fn ne(self, o: f64) -> bool {
        self != o
    }
    #[inline(always)]
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn not_le(self, o: f64) -> bool {
        !(self <= o)
    }
    #[inline(always)]
    fn not_finite(self) -> bool {
        !self.is_finite()
    }
    #[inline(always)]
    fn or(a: bool, b: bool) -> bool {
        a | b
    }
    #[inline(always)]
    fn select(m: bool, yes: f64, no: f64) -> f64 {
        if m {
            yes
        } else {
            no
        }
    }
    #[inline(always)]
    fn keep(m: bool, x: f64) -> f64 {
        if m {
            x
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
}

/// (a0·b0 + a1·b1) + a2·b2.
#[inline(always)]
pub fn dot3<T: Lanes>(a: [T; 3], b: [T; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Minimum image of one component `raw` ∈ (−L, L) of a separation: `half` = ½L, `neg_half`
/// = −½L (a compare beats `round` in the force loop).
#[inline(always)]
pub fn min_image<T: Lanes>(raw: T, l: T, half: T, neg_half: T) -> T {
    let v = T::select(raw.gt(half), raw - l, raw);
    T::select(raw.lt(neg_half), raw + l, v)
}

/// A coordinate less than one edge `l` outside [0, l) brought into it (the integrator stops a
/// particle that moves farther than its radius in one step).
#[inline(always)]
pub fn wrap<T: Lanes>(x: T, l: T) -> T {
    let zero = T::splat(0.0);
    let down = T::select(x.ge(l), x - l, x);
    // −tiny + L rounds to L: keep the half-open interval.
    let up = x + l;
    let up = T::select(up.ge(l), zero, up);
    T::select(x.lt(zero), up, down)
}
