//! The seeding lattice and the particle-volume calibration that makes still water read its depth.

use glam::DVec2;

use super::kernel::KernelSet;

/// A rectangular lattice of seeding sites over a domain: `origin + (i, j) · step`.
///
/// The step along each axis is the requested spacing stretched so that a whole number of
/// sites fits the domain, with the first and last sites half a step from the ends. That makes
/// the mirror image of the lattice across a wall continue it exactly (so walls cause no height
/// deficiency), makes a periodic axis tile seamlessly, and makes bodies that touch share one
/// lattice, so a seam between two bodies has neither a gap nor doubled particles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    /// The first site, relative to the domain minimum.
    pub origin: DVec2,
    /// Site distance along x and y.
    pub step: DVec2,
    /// Site counts along x and y.
    pub counts: [u64; 2],
}

impl Lattice {
    /// The lattice over a domain of extent `size` for a requested `spacing`.
    pub fn for_domain(size: DVec2, spacing: f64) -> Self {
        let n = |len: f64| (len / spacing).round().max(1.0);
        let (nx, ny) = (n(size.x), n(size.y));
        let step = DVec2::new(size.x / nx, size.y / ny);
        Lattice { origin: step * 0.5, step, counts: [nx as u64, ny as u64] }
    }

    /// Site `(i, j)`, relative to the domain minimum.
    pub fn site(&self, i: u64, j: u64) -> DVec2 {
        self.origin + DVec2::new(i as f64, j as f64) * self.step
    }

    /// The index ranges of the sites inside the box `[lo, hi]` (relative coordinates).
    pub fn index_box(&self, lo: DVec2, hi: DVec2) -> [std::ops::Range<u64>; 2] {
        let range = |lo: f64, hi: f64, o: f64, s: f64, n: u64| {
            let a = ((lo - o) / s).ceil().max(0.0) as u64;
            let b = (((hi - o) / s).floor() + 1.0).clamp(0.0, n as f64) as u64;
            a.min(b)..b
        };
        [
            range(lo.x, hi.x, self.origin.x, self.step.x, self.counts[0]),
            range(lo.y, hi.y, self.origin.y, self.step.y, self.counts[1]),
        ]
    }
}

/// `Σ_(i,j) W(|(i·sx, j·sy)|)` over an infinite lattice of steps `step`: the height a lattice
/// of unit-volume particles reads at a site.
///
/// `V = depth · sx · sy` would assume this sum is `1/(sx·sy)`; it is not (it is off by 1–27%
/// depending on the kernel and smoothing ratio), so particle volumes are calibrated as
/// `V = depth / kernel_sum` and a still body reads its own depth to float rounding.
pub fn kernel_sum(kernels: &KernelSet, step: DVec2) -> f64 {
    let reach = |s: f64| (kernels.h as f64 / s).ceil() as i64 + 1;
    let (rx, ry) = (reach(step.x), reach(step.y));
    let mut sum = 0.0;
    for j in -ry..=ry {
        for i in -rx..=rx {
            let d = DVec2::new(i as f64 * step.x, j as f64 * step.y);
            sum += kernels.w(d.length_squared() as f32) as f64;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sph::kernel::KernelChoice;

    #[test]
    fn lattice_fits_domain_and_halves_the_gap_at_the_ends() {
        let l = Lattice::for_domain(DVec2::new(1.0, 0.33), 0.1);
        assert_eq!(l.counts, [10, 3]);
        assert!((l.origin.x - 0.05).abs() < 1e-12 && (l.step.y - 0.11).abs() < 1e-12);
        let last = l.site(9, 2);
        assert!((1.0 - last.x - 0.05).abs() < 1e-12 && (0.33 - last.y - 0.055).abs() < 1e-12);
        let [rx, ry] = l.index_box(DVec2::new(0.2, 0.0), DVec2::new(0.5, 0.33));
        assert_eq!((rx, ry), (2..5, 0..3));
    }

    #[test]
    fn kernel_sum_is_not_one_over_cell_area() {
        // The reason for calibration: the sum is measurably off 1/s² for both kernel sets.
        for choice in [KernelChoice::Paper, KernelChoice::Consistent] {
            let s = 0.02;
            let k = KernelSet::new(choice, (2.0 * s) as f32);
            let ratio = kernel_sum(&k, DVec2::splat(s)) * s * s;
            assert!((ratio - 1.0).abs() > 1e-3, "{choice:?}: {ratio}");
            assert!((ratio - 1.0).abs() < 0.3, "{choice:?}: {ratio}");
        }
    }
}
