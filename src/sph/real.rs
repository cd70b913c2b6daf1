//! Scalar or lane-wise f32 arithmetic, so each kernel formula is written once and evaluated
//! both on one pair ([`f32`]) and on four or eight pairs at a time ([`F32x4`]: one SSE
//! register; [`F32x8`]: one AVX register, or two SSE registers where the build lacks AVX).
//!
//! Every operation used is IEEE-exact per lane (add, sub, mul, div, sqrt) or a select, so a
//! lane computes bit for bit what the scalar code computes: grouping particles into lanes
//! changes speed, never results.

use std::ops::{Add, Div, Mul, Sub};

pub use wide::{f32x4 as F32x4, f32x8 as F32x8};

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

/// The lane types implement [`Real`] lane by lane with the same operations.
macro_rules! impl_real_for_lanes {
    ($($t:ty),*) => {$(
        impl Real for $t {
            #[inline(always)]
            fn splat(x: f32) -> Self {
                <$t>::splat(x)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            /// `maxps(self, floor)` is `self > floor ? self : floor` (with `floor` for NaN):
            /// one instruction, and exactly the scalar definition.
            #[inline(always)]
            fn at_least(self, floor: f32) -> Self {
                self.fast_max(<$t>::splat(floor))
            }
            #[inline(always)]
            fn above(self, t: f32) -> Self {
                self.simd_gt(<$t>::splat(t)).select(<$t>::splat(1.0), <$t>::splat(0.0))
            }
            /// `minps(self, 0)` is `self < 0 ? self : 0`, as [`at_least`](Real::at_least).
            #[inline(always)]
            fn negative_part(self) -> Self {
                self.fast_min(<$t>::splat(0.0))
            }
        }
    )*};
}

impl_real_for_lanes!(F32x4, F32x8);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_match_scalars_bit_for_bit() {
        let xs = [-1.5f32, 0.0, 2.25, f32::NAN, -0.0, 0.1, 0.5, f32::INFINITY];
        let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        let check = |l: usize, x: f32, ops: [f32; 4]| {
            assert!(same(ops[0], x.at_least(0.5)), "at_least {x} (lane {l})");
            assert!(same(ops[1], x.above(0.1)), "above {x} (lane {l})");
            assert!(same(ops[2], x.negative_part()), "negative_part {x} (lane {l})");
            assert!(same(ops[3], (x * x).sqrt()), "sqrt {x} (lane {l})");
        };
        let v4 = F32x4::new(xs[..4].try_into().unwrap());
        let r4 = [v4.at_least(0.5), v4.above(0.1), v4.negative_part(), Real::sqrt(v4 * v4)].map(|r| r.to_array());
        let v8 = F32x8::new(xs);
        let r8 = [v8.at_least(0.5), v8.above(0.1), v8.negative_part(), Real::sqrt(v8 * v8)].map(|r| r.to_array());
        for (l, &x) in xs.iter().enumerate() {
            if l < 4 {
                check(l, x, r4.map(|r| r[l]));
            }
            check(l, x, r8.map(|r| r[l]));
        }
    }
}
