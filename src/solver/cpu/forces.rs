//! Force passes: pressure (eq. 20) with the artificial viscosity fused in, the walls' mirror
//! images, viscosity (eq. 24) and the virtual particles of objects (sect. 4.5).
//!
//! Every pass is a gather: particle `i` sums over its neighbours in a fixed order and writes
//! only its own acceleration, so results do not depend on the thread count. The pressure
//! pass, the hottest, runs in lane groups; the image, object and viscous passes one particle
//! at a time through the same pair formula.

use std::ops::Range;

use glam::Vec2;
use rayon::prelude::*;

use super::groups::{for_each_group, for_each_image, shifted, vec2s, within, Group, Lanes, CHUNK};
use super::height::MIN_CHUNK;
use crate::par::Leaves;
use crate::sph::{KernelSet, Neighbourhood, PairKernel, Real, Walls};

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
    /// The velocity components and the height and wave speed of a group's lanes.
    #[inline(always)]
    fn lanes<const AV: bool>(&self, g: &Group) -> ((Lanes, Lanes), Peer<Lanes>) {
        let u = g.lanes(self.vel);
        let me = Peer { h: g.load(self.h), c: if AV { g.load(self.c) } else { Lanes::splat(0.0) } };
        ((Lanes::new(u.map(|u| u.x)), Lanes::new(u.map(|u| u.y))), me)
    }

    /// Height and wave speed of particle `j` (wave speed 0 when the pass does not use it).
    #[inline(always)]
    fn peer<const AV: bool>(&self, j: usize) -> Peer<f32> {
        Peer { h: self.h[j], c: if AV { self.c[j] } else { 0.0 } }
    }
}

/// A particle's height and wave speed `√(g h)`, as the pair terms read them.
#[derive(Debug, Clone, Copy)]
struct Peer<R> {
    h: R,
    c: R,
}

/// Displacement `d_ij = x_i − x_j` of a pair and its squared length.
#[derive(Debug, Clone, Copy)]
struct Offset<R> {
    dx: R,
    dy: R,
    r2: R,
}

impl Offset<f32> {
    fn of(d: Vec2, r2: f32) -> Self {
        Offset { dx: d.x, dy: d.y, r2 }
    }
}

/// Constants of the pressure passes.
#[derive(Debug, Clone, Copy)]
pub struct PressureParams {
    /// Smoothing length `H`.
    pub h: f32,
    /// Gravity.
    pub g: f32,
    /// Artificial viscosity α.
    pub alpha: f32,
}

impl PressureParams {
    /// The constants of a solver's parameters.
    pub fn of(prm: &crate::solver::Params) -> PressureParams {
        PressureParams { h: prm.kernels.h, g: prm.gravity, alpha: prm.alpha }
    }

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
    /// one, `Π = −α (c_i + c_j) H min(u_ij·d_ij, 0) / ((r² + 0.01H²)(h_i + h_j))`, so that it
    /// runs in SIMD lanes (`swp bench step --artificial-viscosity 0` shows the term's cost).
    /// Beyond the support `F = 0`, so the weight is an exact zero.
    #[inline(always)]
    fn pair<R: Real, K: PairKernel, const AV: bool>(
        &self,
        k: &K,
        o: Offset<R>,
        vol_j: R,
        du: (R, R),
        me: Peer<R>,
        peer: Peer<R>,
    ) -> R {
        let f = k.grad_over_r(o.r2);
        let mut p = R::splat(self.g);
        if AV {
            let vr = (du.0 * o.dx + du.1 * o.dy).negative_part();
            let hl = self.h;
            // The same operations in the same order as `shaders/pair.wgsl`, so that the two
            // backends agree exactly where the GPU tests expect it.
            p = p - R::splat(self.alpha) * (me.c + peer.c) * R::splat(hl) * vr
                / ((o.r2 + R::splat(0.01 * hl * hl)) * (me.h + peer.h));
        }
        R::splat(0.0) - vol_j * p * f
    }

    /// One scalar pair: what the image and object passes use.
    #[inline(always)]
    fn pair1<K: PairKernel, const AV: bool>(
        &self,
        k: &K,
        o: Offset<f32>,
        vol_j: f32,
        du: Vec2,
        me: Peer<f32>,
        peer: Peer<f32>,
    ) -> f32 {
        self.pair::<f32, K, AV>(k, o, vol_j, (du.x, du.y), me, peer)
    }
}

/// `a_i = −g Σ_j V_j ∇W_ij` (+ artificial viscosity): overwrites `acc`. In lane groups (see
/// [`super::groups`]): each candidate is loaded once per group and evaluated on all the group's lanes.
pub fn pressure<K: PairKernel, const AV: bool>(w: &Sources, c: &PressureParams, k: &K, acc: &mut [Vec2]) {
    acc.par_chunks_mut(CHUNK).enumerate().leaves().for_each(|(chunk, out)| {
        let lo = chunk * CHUNK;
        for_each_group(&w.n, lo, lo + out.len(), |g| {
            let p = g.lanes(w.n.pos);
            let ((ux, uy), me) = w.lanes::<AV>(&g);
            let (mut ax, mut ay) = (Lanes::splat(0.0), Lanes::splat(0.0));
            g.for_each_run(&w.n, |a, b, shift| {
                let (px, py) = shifted(&p, shift);
                // Zipped slices rather than indices: no bounds check per candidate and array.
                // Without the artificial viscosity the wave speeds are not read (the heights
                // stand in for them so that the zip runs the full length).
                let cs = if AV { &w.c[a..b] } else { &w.h[a..b] };
                let run = w.n.pos[a..b].iter().zip(&w.vel[a..b]).zip(&w.h[a..b]).zip(cs).zip(&w.vol[a..b]);
                for ((((x, v), &hj), &cj), &vol) in run {
                    let (dx, dy) = (px - Lanes::splat(x.x), py - Lanes::splat(x.y));
                    let o = Offset { dx, dy, r2: dx * dx + dy * dy };
                    let peer = Peer { h: Lanes::splat(hj), c: Lanes::splat(if AV { cj } else { 0.0 }) };
                    let du = (ux - Lanes::splat(v.x), uy - Lanes::splat(v.y));
                    let wt = c.pair::<Lanes, K, AV>(k, o, Lanes::splat(vol), du, me, peer);
                    ax += dx * wt;
                    ay += dy * wt;
                }
            });
            g.store(out, lo, vec2s(ax, ay));
        });
    });
}

/// Adds the pressure (and artificial viscosity) of the walls' mirror images, in lane groups.
///
/// The image of particle `j` across a wall sits at `M x_j` with velocity `M u_j`; its
/// displacement to `x_i` is `flip · (M x_i − x_j)` (see [`Walls`]). Only the particles in
/// `slots` (from [`Walls::slots`]) can have images.
pub fn wall_pressure<K: PairKernel, const AV: bool>(
    w: &Sources,
    walls: &Walls,
    slots: &[Range<usize>],
    c: &PressureParams,
    k: &K,
    acc: &mut [Vec2],
) {
    acc.par_chunks_mut(CHUNK).enumerate().leaves().for_each(|(chunk, out)| {
        let lo = chunk * CHUNK;
        within(slots, lo, lo + out.len()).for_each(|r| {
            for_each_group(&w.n, r.start, r.end, |g| {
                let p = g.lanes(w.n.pos);
                let ((ux, uy), me) = w.lanes::<AV>(&g);
                let mut sum = None;
                for_each_image(g.len, &p, walls, w.n.geo, |m| {
                    let (ax, ay) = sum.get_or_insert((Lanes::splat(0.0), Lanes::splat(0.0)));
                    let (fx, fy) = (Lanes::splat(m.flip.x), Lanes::splat(m.flip.y));
                    m.for_each_run(&w.n, |a, b, shift| {
                        let (mx, my) = (m.x + Lanes::splat(shift.x), m.y + Lanes::splat(shift.y));
                        for j in a..b {
                            let (x, v) = (w.n.pos[j], w.vel[j] * m.flip);
                            let (dmx, dmy) = (mx - Lanes::splat(x.x), my - Lanes::splat(x.y));
                            let r2 = dmx * dmx + dmy * dmy;
                            let o = Offset { dx: dmx * fx, dy: dmy * fy, r2 };
                            let peer = w.peer::<AV>(j);
                            let peer = Peer { h: Lanes::splat(peer.h), c: Lanes::splat(peer.c) };
                            let du = (ux - Lanes::splat(v.x), uy - Lanes::splat(v.y));
                            let wt = c.pair::<Lanes, K, AV>(k, o, Lanes::splat(w.vol[j]), du, me, peer);
                            *ax += o.dx * wt;
                            *ay += o.dy * wt;
                        }
                    });
                });
                if let Some((ax, ay)) = sum {
                    g.add(out, lo, vec2s(ax, ay));
                }
            })
        });
    });
}

/// The pressure (and artificial viscosity) of objects' virtual particles on water, the same
/// pair force as between water particles: calls `f(j, a)` for each virtual particle `j` near
/// water particle `i`, in a fixed order, with the acceleration `a` it gives `i`: the terms the
/// object-force pass sums, and whose reactions `−ρ V_i a` are the water's force on the objects.
#[inline(always)]
pub fn object_pairs<K: PairKernel, const AV: bool>(
    water: &Sources,
    virt: &Sources,
    c: &PressureParams,
    k: &K,
    i: usize,
    mut f: impl FnMut(usize, Vec2),
) {
    let (p, u, me) = (water.n.pos[i], water.vel[i], water.peer::<AV>(i));
    virt.n.for_each(p, c.h * c.h, |j, d, r2| {
        f(j, d * c.pair1::<K, AV>(k, Offset::of(d, r2), virt.vol[j], u - virt.vel[j], me, virt.peer::<AV>(j)));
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
    acc.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).leaves().for_each(|(i, ai)| {
        let (p, u) = (w.n.pos[i], w.vel[i]);
        let mut a = Vec2::ZERO;
        let hi = w.h[i];
        w.n.for_each(p, k.h2, |j, _, r2| {
            a += (w.vel[j] - u) * (2.0 * w.vol[j] / (hi + w.h[j]) * k.viscosity_weight(r2));
        });
        *ai += nu * a;
    });
}

#[cfg(test)]
mod tests {
    use super::super::groups::clouds;
    use super::*;
    use crate::sph::KernelChoice;

    #[test]
    fn grouped_pressures_equal_the_one_particle_gathers() {
        for choice in [KernelChoice::Paper, KernelChoice::Consistent] {
            let set = KernelSet::new(choice, 0.1);
            for (case, cl) in clouds(1500, set.h).iter().enumerate() {
                let pos = &cl.pos;
                let h: Vec<f32> = cl.vol.iter().map(|v| 0.2 + 0.3 * v).collect();
                let c: Vec<f32> = h.iter().map(|h| (9.81 * h).sqrt()).collect();
                let vel: Vec<Vec2> = pos.iter().map(|p| Vec2::new((7.0 * p.y).sin(), (5.0 * p.x).cos())).collect();
                let w = Sources { n: cl.n(), vel: &vel, h: &h, vol: &cl.vol, c: &c };
                let prm = PressureParams { h: set.h, g: 9.81, alpha: 0.3 };
                let mut grouped = vec![Vec2::ZERO; pos.len()];
                let mut walled = vec![Vec2::ONE; pos.len()];
                crate::with_kernels!(set, k => {
                    pressure::<_, true>(&w, &prm, &k, &mut grouped);
                    wall_pressure::<_, true>(&w, &cl.walls, &cl.slots, &prm, &k, &mut walled);
                    for (i, &p) in pos.iter().enumerate() {
                        let (u, me) = (vel[i], w.peer::<true>(i));
                        let pair = |d: Vec2, r2, j: usize, du| d * prm.pair1::<_, true>(&k, Offset::of(d, r2), cl.vol[j], du, me, w.peer::<true>(j));
                        let mut a = Vec2::ZERO;
                        w.n.for_each(p, set.h2, |j, d, r2| a += pair(d, r2, j, u - vel[j]));
                        assert!(grouped[i] == a, "{choice:?} case {case} particle {i}: {} vs {a}", grouped[i]);
                        let mut images = Vec2::ZERO;
                        cl.walls.for_each_image(p, |m, flip| {
                            w.n.for_each(m, set.h2, |j, dm, r2| images += pair(dm * flip, r2, j, u - vel[j] * flip))
                        });
                        let want = if cl.walls.near(p) { Vec2::ONE + images } else { Vec2::ONE };
                        assert!(walled[i] == want, "{choice:?} case {case} particle {i}: {} vs {want} (images)", walled[i]);
                    }
                });
            }
        }
    }
}
