//! Force passes: pressure (eq. 20) with the artificial viscosity fused in, the walls' mirror
//! images, viscosity (eq. 24) and the virtual particles of objects (sect. 4.5).
//!
//! Every pass is a gather: particle `i` sums over its neighbours in a fixed order and writes
//! only its own acceleration, so results do not depend on the thread count.

use glam::Vec2;
use rayon::prelude::*;

use super::height::MIN_CHUNK;
use crate::sph::{KernelSet, Neighbourhood, Walls};

/// What the pressure-type passes read about a set of particles.
#[derive(Debug, Clone, Copy)]
pub struct Sources<'a> {
    /// Positions in cell order and their grid.
    pub n: Neighbourhood<'a>,
    /// Velocities.
    pub vel: &'a [Vec2],
    /// Heights (for virtual particles: the depth their object stands for).
    pub h: &'a [f32],
    /// Volumes.
    pub vol: &'a [f32],
    /// Wave speeds `√(g h)`, computed once per step for the artificial viscosity (empty
    /// without it).
    pub c: &'a [f32],
}

impl Sources<'_> {
    /// Height and wave speed of particle `j` (wave speed 0 when the pass does not use it).
    #[inline]
    fn peer<const AV: bool>(&self, j: usize) -> Peer {
        Peer { h: self.h[j], c: if AV { self.c[j] } else { 0.0 } }
    }
}

/// A particle's height and wave speed `√(g h)`, as the pair terms read them.
#[derive(Debug, Clone, Copy)]
struct Peer {
    h: f32,
    c: f32,
}

/// Constants of the pressure passes.
#[derive(Debug, Clone, Copy)]
pub struct PressureParams {
    /// Kernels.
    pub k: KernelSet,
    /// Gravity.
    pub g: f32,
    /// Artificial viscosity α.
    pub alpha: f32,
}

impl PressureParams {
    /// The weight `w` of one pair in `a_i += w · d_ij`, with `d_ij = x_i − x_j`.
    ///
    /// Pressure (eq. 20): `−g V_j F(r)/r`. With `AV`, Monaghan's artificial viscosity for the
    /// shallow water equations adds `−V_j Π_ij F(r)/r`, with
    /// `Π_ij = −α c̄ μ_ij / h̄`, `μ_ij = H (u_ij·d_ij)/(r² + 0.01 H²)` for approaching pairs
    /// (`u_ij·d_ij < 0`) and 0 otherwise, `c̄` and `h̄` the pair's mean wave speed and height.
    /// It is antisymmetric like the pressure term, so momentum is still conserved, and it
    /// only removes energy: it damps the lattice mode and the oscillations behind bores.
    ///
    /// Written without a branch (`min(u_ij·d_ij, 0)`) and with the two divisions merged into
    /// one, `Π = −α (c_i + c_j) H min(u_ij·d_ij, 0) / ((r² + 0.01H²)(h_i + h_j))`: the
    /// approaching test is a coin flip in a moving flow and mispredicted branches cost more than
    /// the arithmetic (`swp bench step --artificial-viscosity 0` shows the term's cost).
    #[inline]
    fn pair<const AV: bool>(&self, d: Vec2, r2: f32, vol_j: f32, du: Vec2, me: Peer, peer: Peer) -> f32 {
        let f = self.k.grad_over_r(r2);
        let mut p = self.g;
        if AV {
            let vr = du.dot(d).min(0.0);
            let hl = self.k.h;
            p -= self.alpha * (me.c + peer.c) * hl * vr / ((r2 + 0.01 * hl * hl) * (me.h + peer.h));
        }
        -vol_j * p * f
    }
}

/// `a_i = −g Σ_j V_j ∇W_ij` (+ artificial viscosity): overwrites `acc`.
pub fn pressure<const AV: bool>(w: &Sources, c: &PressureParams, acc: &mut [Vec2]) {
    acc.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).for_each(|(i, ai)| {
        let (p, u, me) = (w.n.pos[i], w.vel[i], w.peer::<AV>(i));
        let mut a = Vec2::ZERO;
        w.n.for_each(p, c.k.h2, |j, d, r2| {
            a += d * c.pair::<AV>(d, r2, w.vol[j], u - w.vel[j], me, w.peer::<AV>(j));
        });
        *ai = a;
    });
}

/// Adds the pressure (and artificial viscosity) of the walls' mirror images.
pub fn wall_pressure<const AV: bool>(w: &Sources, walls: &Walls, c: &PressureParams, acc: &mut [Vec2]) {
    acc.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).for_each(|(i, ai)| {
        let p = w.n.pos[i];
        if !walls.near(p) {
            return;
        }
        let (u, me) = (w.vel[i], w.peer::<AV>(i));
        let mut a = Vec2::ZERO;
        walls.for_each_image(p, |m, flip| {
            w.n.for_each(m, c.k.h2, |j, dm, r2| {
                let d = dm * flip;
                a += d * c.pair::<AV>(d, r2, w.vol[j], u - w.vel[j] * flip, me, w.peer::<AV>(j));
            });
        });
        *ai += a;
    });
}

/// Adds the pressure (and artificial viscosity) of objects' virtual particles on water: the
/// same pair force as between water particles (one-way: nothing acts back on the object).
pub fn object_force<const AV: bool>(water: &Sources, virt: &Sources, c: &PressureParams, acc: &mut [Vec2]) {
    if virt.n.pos.is_empty() {
        return;
    }
    acc.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).for_each(|(i, ai)| {
        let (p, u, me) = (water.n.pos[i], water.vel[i], water.peer::<AV>(i));
        let mut a = Vec2::ZERO;
        virt.n.for_each(p, c.k.h2, |k, d, r2| {
            a += d * c.pair::<AV>(d, r2, virt.vol[k], u - virt.vel[k], me, virt.peer::<AV>(k));
        });
        *ai += a;
    });
}

/// Adds the viscous acceleration of eq. (24) in its Galilean-invariant form,
/// `ν Σ_j V_j (u_j − u_i)/h̄_ij L(r_ij)`.
///
/// The paper prints `u_j` where this has `u_j − u_i`. Since `Σ V_j/h_j L_ij` is not zero, the
/// printed form accelerates water that moves uniformly (and depends on the frame of
/// reference); the difference form vanishes for uniform flow and has the same limit `ν∇²u`
/// for smooth flow. The pair's mean height `h̄_ij = ½(h_i + h_j)` stands in for `h_j` so that
/// the pair forces `V_i a_i` and `V_j a_j` are exactly opposite: momentum is conserved.
pub fn viscosity(w: &Sources, k: &KernelSet, nu: f32, acc: &mut [Vec2]) {
    acc.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).for_each(|(i, ai)| {
        let (p, u) = (w.n.pos[i], w.vel[i]);
        let mut a = Vec2::ZERO;
        let hi = w.h[i];
        w.n.for_each(p, k.h2, |j, _, r2| {
            a += (w.vel[j] - u) * (2.0 * w.vol[j] / (hi + w.h[j]) * k.viscosity_weight(r2));
        });
        *ai += nu * a;
    });
}
