//! Scalar or four-lane f32 arithmetic, so each kernel formula is written once and evaluated
//! both on one pair ([`f32`]) and on four pairs at a time ([`F32x4`], SSE on x86-64).
//!
//! Every operation used is IEEE-exact per lane (add, sub, mul, div, sqrt) or a select, so a
//! lane computes bit for bit what the scalar code computes: grouping particles into lanes
//! changes speed, never results.

use std::ops::{Add, Div, Mul, Sub};

pub use wide::f32x4 as F32x4;

/// The arithmetic the kernels need.
pub trait Real: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> {
    /// Every lane `x`.
    fn splat(x: f32) -> Self;
    /// Correctly rounded square root.
    fn sqrt(self) -> Self;
    /// `self` where `self > floor`, else `floor` (`floor` where `self` is NaN).
    fn at_least(self, floor: f32) -> Self;
    /// 1 where `self > t`, else 0.
    fn above(self, t: f32) -> Self;
    /// `self` where `self < 0`, else 0.
    fn negative_part(self) -> Self;
}

impl Real for f32 {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    #[inline(always)]
    fn at_least(self, floor: f32) -> Self {
        if self > floor {
            self
        } else {
            floor
        }
    }
    #[inline(always)]
    fn above(self, t: f32) -> Self {
        if self > t {
            1.0
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn negative_part(self) -> Self {
        if self < 0.0 {
            self
        } else {
            0.0
        }
    }
}

impl Real for F32x4 {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        F32x4::splat(x)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        F32x4::sqrt(self)
    }
    #[inline(always)]
    fn at_least(self, floor: f32) -> Self {
        let floor = F32x4::splat(floor);
        self.simd_gt(floor).select(self, floor)
    }
    #[inline(always)]
    fn above(self, t: f32) -> Self {
        self.simd_gt(F32x4::splat(t)).select(F32x4::splat(1.0), F32x4::splat(0.0))
    }
    #[inline(always)]
    fn negative_part(self) -> Self {
        let zero = F32x4::splat(0.0);
        self.simd_lt(zero).select(self, zero)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_match_scalars_bit_for_bit() {
        let xs = [-1.5f32, 0.0, 2.25, f32::NAN];
        let v = F32x4::new(xs);
        let lanes = |r: F32x4| r.to_array();
        for (l, &x) in xs.iter().enumerate() {
            let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
            assert!(same(lanes(v.at_least(0.5))[l], x.at_least(0.5)), "at_least {x}");
            assert!(same(lanes(v.above(0.1))[l], x.above(0.1)), "above {x}");
            assert!(same(lanes(v.negative_part())[l], x.negative_part()), "negative_part {x}");
            assert!(same(lanes(Real::sqrt(v * v))[l], (x * x).sqrt()), "sqrt {x}");
        }
    }
}
