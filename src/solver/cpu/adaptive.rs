//! The passes of an adaptive smoothing length (`solver.smoothing = "adaptive"`): every
//! particle `i` has its own `H_i` (see [`crate::sph::smoothing`]), solved with its height.
//!
//! With per-particle `H` the height (eq. 13) becomes `h_i = Σ_j V_j W(r_ij, H_i)`, and the
//! pressure force that is exactly `−∂E/∂x_i` of `E = ½ g Σ V_i h_i` (Springel & Hernquist
//! 2002; for the shallow water equations Vacondio, Rogers & Stansby 2012) is
//!
//! `a_i = −(g/2) Σ_j V_j [∇W(r_ij, H_i)/Ω_i + ∇W(r_ij, H_j)/Ω_j]`,
//!
//! eq. (20) with the pair's two kernels averaged and each divided by its particle's grad-h
//! factor `Ω`. It is antisymmetric in `i` and `j`, so `Σ V_i a_i = 0`: momentum is conserved
//! as with a fixed `H`; with `consistent` kernels so is the energy of the semi-discrete
//! scheme, as far as `H` solves its law (one Newton step a time step). With fixed `H`
//! (`Ω = 1`) it is eq. (20) again. The artificial viscosity acts along the same mean gradient
//! at the pair's mean smoothing length `H̄_ij = ½(H_i + H_j)`, and the viscous term at `H̄_ij`,
//! which keeps both antisymmetric too.
//!
//! Wall images are gathered inside each pass (a particle near a wall needs them in its height
//! solve, so there is no separate image pass), and the passes run one particle at a time
//! rather than in the lane groups of the fixed-`H` passes: each pair has two smoothing
//! lengths, so a group's candidates share no kernel constants. Every pass is a gather in a
//! fixed order, so results do not depend on the thread count.

use glam::Vec2;
use rayon::prelude::*;

use super::forces::{PressureParams, Sources};
use super::height::MIN_CHUNK;
use crate::par::Leaves;
use crate::solver::AdaptiveParams;
use crate::sph::smoothing::height_sums;
use crate::sph::{KernelChoice, Neighbourhood, Walls};

use crate::sph::smoothing::FIRST_ITERATIONS;

/// Calls `f(j, d, r², flip)` for every particle `j` within `radius(q)` of each query point
/// `q`: `p` itself and, near a wall, its mirror images. `d` is the displacement from `j` (or
/// its image) to `p`, and `flip` mirrors `j`'s velocity into its image's (1 on both axes for
/// `j` itself).
#[inline]
fn for_each_neighbour(
    n: &Neighbourhood,
    walls: &Walls,
    p: Vec2,
    radius: impl Fn(Vec2) -> f32,
    mut f: impl FnMut(usize, Vec2, f32, Vec2),
) {
    n.for_each_within(p, radius(p), |j, d, r2| f(j, d, r2, Vec2::ONE));
    if walls.near(p) {
        walls.for_each_image(p, |m, flip| n.for_each_within(m, radius(m), |j, dm, r2| f(j, dm * flip, r2, flip)));
    }
}

/// How far one height solve may move the smoothing lengths that are known: Newton steps, and
/// the most `H` may grow by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solve {
    /// Newton steps (0: the heights are only read at the lengths there are).
    pub iterations: u32,
    /// Largest `H_new / H_old`: [`STEP_GROWTH`] in a step.
    pub growth: f32,
}

/// Solves every particle's smoothing length with its height, from the `H` in `smoothing`
/// (the last step's) as far as `solve` allows, or where it is 0 (unknown) from `H₀` in
/// [`FIRST_ITERATIONS`] steps up to the cap: writes `smoothing`, `h` and the grad-h factors
/// `omega`. Wall images count, so a still body keeps `H₀` up to the wall.
#[allow(clippy::too_many_arguments)] // the particles, the walls, the law and three outputs
pub fn height(
    n: &Neighbourhood,
    vol: &[f32],
    walls: &Walls,
    a: &AdaptiveParams,
    solve: Solve,
    smoothing: &mut [f32],
    h: &mut [f32],
    omega: &mut [f32],
) {
    let choice = a.law.choice;
    (smoothing, h, omega).into_par_iter().enumerate().with_min_len(MIN_CHUNK).leaves().for_each_init(
        Vec::new,
        |near: &mut Vec<(f32, f32)>, (i, (hs, hi, om))| {
            // The candidates are gathered once; each Newton step re-evaluates only their kernels.
            let cap = a.law.bounds().1;
            let (guess, most, iterations) = match *hs {
                h if h > 0.0 => (h, (solve.growth * h).min(cap), solve.iterations),
                _ => (a.law.h0, cap, FIRST_ITERATIONS),
            };
            near.clear();
            for_each_neighbour(n, walls, n.pos[i], |_| most, |j, _, r2, _| near.push((r2.sqrt(), vol[j])));
            let rest = vol[i] * a.rest_sum;
            let solved = a.law.solve_within(rest, guess, iterations, most, |hk| height_sums(choice, near, hk));
            (*hs, *hi, *om) = (solved.h, solved.height, solved.omega);
        },
    );
}

/// Fills `reach` with, per cell, the largest `H_j` of any particle `j` within `cap` (the
/// largest `H` there is) of the cell: every particle whose kernel covers a point of the cell
/// lies within its `H_j` of it, so a gather from that point within `reach[cell]` finds every
/// pair either side's kernel reaches. The per-cell maxima are dilated by a separable
/// running maximum over `⌈cap / cell⌉` cells along x, then along y (wrapping on periodic axes).
pub fn reach(n: &Neighbourhood, smoothing: &[f32], cap: f32, reach: &mut Vec<f32>, scratch: &mut Vec<f32>) {
    let geo = n.geo;
    let [nx, ny] = geo.dims;
    let own = |c: usize| smoothing[n.start[c] as usize..n.start[c + 1] as usize].iter().fold(0.0f32, |m, &h| m.max(h));
    (0..geo.cell_count()).into_par_iter().with_min_len(MIN_CHUNK).map(own).collect_into_vec(reach);
    let [kx, ky] = geo.cells_within(cap);
    let wrap = geo.wrap.map(|w| w == crate::sph::AxisWrap::Periodic);
    // One axis: `along(c, d)` is the cell `d` steps from `c` along it (`None` off a clamped end).
    let dilate = |from: &[f32], to: &mut Vec<f32>, k: i32, len: i32, periodic: bool, stride: i32| {
        (0..geo.cell_count())
            .into_par_iter()
            .with_min_len(MIN_CHUNK)
            .map(|c| {
                let (c, at) = (c as i32, (c as i32 / stride) % len);
                (-k..=k)
                    .filter_map(|d| {
                        let q = at + d;
                        let q = if periodic { q.rem_euclid(len) } else { q };
                        (0..len).contains(&q).then(|| from[(c + (q - at) * stride) as usize])
                    })
                    .fold(0.0f32, f32::max)
            })
            .collect_into_vec(to);
    };
    dilate(reach, scratch, kx, nx, wrap[0], 1);
    dilate(scratch, reach, ky, ny, wrap[1], nx);
}

/// What one side of a pair contributes to its force.
#[derive(Debug, Clone, Copy)]
struct Side {
    /// Height `h`.
    height: f32,
    /// Wave speed `√(g h)` (0 without the artificial viscosity).
    wave: f32,
    /// Smoothing length `H`.
    smoothing: f32,
    /// `1 / H`.
    inv_h: f32,
    /// [`KernelChoice::grad_scale`]`(H) / Ω`.
    scale: f32,
}

/// The smoothing lengths of the water and what the force passes derive from them once per
/// particle, beside its [`Sources`].
#[derive(Debug, Clone, Copy)]
pub struct Lengths<'a> {
    /// `H_j`, per particle.
    pub smoothing: &'a [f32],
    /// `1 / H_j`.
    pub inv_h: &'a [f32],
    /// `grad_scale(H_j) / Ω_j`: particle `j`'s gradient kernel over its grad-h factor is
    /// `scale_j · grad_shape(r, 1/H_j)`.
    pub scale: &'a [f32],
    /// Per cell of the grid, the radius that finds every pair ([`reach`]).
    pub reach: &'a [f32],
    /// `H₀`, which objects' virtual particles keep.
    pub h0: f32,
}

/// Fills `inv_h` and `scale` of [`Lengths`] from the solved smoothing lengths and grad-h factors.
pub fn derive(choice: KernelChoice, smoothing: &[f32], omega: &[f32], inv_h: &mut Vec<f32>, scale: &mut Vec<f32>) {
    smoothing.par_iter().with_min_len(MIN_CHUNK).map(|&h| 1.0 / h).collect_into_vec(inv_h);
    let scaled = smoothing.par_iter().zip(omega).with_min_len(MIN_CHUNK);
    scaled.map(|(&h, &o)| choice.grad_scale(h) / o).collect_into_vec(scale);
}

impl Lengths<'_> {
    fn side<const AV: bool>(&self, s: &Sources, j: usize) -> Side {
        let (smoothing, inv_h, scale) = (self.smoothing[j], self.inv_h[j], self.scale[j]);
        Side { height: s.h[j], wave: if AV { s.c[j] } else { 0.0 }, smoothing, inv_h, scale }
    }

    /// The radius a gather from `q` (inside the domain or not) must search.
    #[inline]
    fn reach_at(&self, n: &Neighbourhood, q: Vec2) -> f32 {
        self.reach[n.geo.cell_of(q) as usize]
    }
}

/// `a_i` of one pair, `d = x_i − x_j` (of `j`'s image where it is one), `du = u_i − u_j`.
///
/// Both terms act along the pair's mean gradient `F̄ = ½(F(H_i)/Ω_i + F(H_j)/Ω_j)`: the
/// pressure as the variational force has it, the artificial viscosity (Monaghan's `Π_ij`, see
/// `PressureParams::pair`) at the pair's mean `H`.
#[inline]
#[allow(clippy::too_many_arguments)] // a pair: the constants, both sides and their geometry
fn pair<const AV: bool>(
    c: &PressureParams,
    choice: KernelChoice,
    me: Side,
    peer: Side,
    d: Vec2,
    r2: f32,
    du: Vec2,
    vol: f32,
) -> Vec2 {
    let r = r2.sqrt();
    let f = 0.5 * (me.scale * choice.grad_shape(r, me.inv_h) + peer.scale * choice.grad_shape(r, peer.inv_h));
    let mut p = c.g;
    if AV {
        let hl = 0.5 * (me.smoothing + peer.smoothing);
        let vr = du.dot(d).min(0.0);
        p -= c.alpha * (me.wave + peer.wave) * hl * vr / ((r2 + 0.01 * hl * hl) * (me.height + peer.height));
    }
    d * (-vol * p * f)
}

/// `a_i = −(g/2) Σ_j V_j [∇W(H_i)/Ω_i + ∇W(H_j)/Ω_j]` (+ artificial viscosity) over the
/// water and its wall images: overwrites `acc`.
pub fn pressure<const AV: bool>(
    w: &Sources,
    lengths: &Lengths,
    walls: &Walls,
    c: &PressureParams,
    choice: KernelChoice,
    acc: &mut [Vec2],
) {
    acc.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).leaves().for_each(|(i, ai)| {
        let (p, u, me) = (w.n.pos[i], w.vel[i], lengths.side::<AV>(w, i));
        let mut a = Vec2::ZERO;
        for_each_neighbour(
            &w.n,
            walls,
            p,
            |q| lengths.reach_at(&w.n, q),
            |j, d, r2, flip| {
                a += pair::<AV>(c, choice, me, lengths.side::<AV>(w, j), d, r2, u - w.vel[j] * flip, w.vol[j]);
            },
        );
        *ai = a;
    });
}

/// [`super::forces::object_pairs`] with adaptive smoothing lengths: `f(j, a)` for each virtual
/// particle `j` near water particle `i`, `a` the acceleration it gives `i`.
#[inline(always)]
pub fn object_pairs<const AV: bool>(
    water: &Sources,
    lengths: &Lengths,
    virt: &Sources,
    c: &PressureParams,
    choice: KernelChoice,
    i: usize,
    mut f: impl FnMut(usize, Vec2),
) {
    let h0 = lengths.h0;
    let (inv_h, scale) = (1.0 / h0, choice.grad_scale(h0));
    let (p, u, me) = (water.n.pos[i], water.vel[i], lengths.side::<AV>(water, i));
    virt.n.for_each_within(p, me.smoothing.max(h0), |j, d, r2| {
        let wave = if AV { virt.c[j] } else { 0.0 };
        let peer = Side { height: virt.h[j], wave, smoothing: h0, inv_h, scale };
        f(j, pair::<AV>(c, choice, me, peer, d, r2, u - virt.vel[j], virt.vol[j]));
    });
}

/// Adds the viscous acceleration of eq. (24) as the fixed-`H` pass has it
/// ([`super::forces::viscosity`]), at the pair's mean smoothing length.
pub fn viscosity(w: &Sources, lengths: &Lengths, choice: KernelChoice, nu: f32, acc: &mut [Vec2]) {
    let smoothing = lengths.smoothing;
    acc.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).leaves().for_each(|(i, ai)| {
        let (p, u, hi, si) = (w.n.pos[i], w.vel[i], w.h[i], smoothing[i]);
        let mut a = Vec2::ZERO;
        w.n.for_each_within(p, lengths.reach_at(&w.n, p), |j, _, r2| {
            let l = choice.viscosity_weight(r2, 0.5 * (si + smoothing[j]));
            a += (w.vel[j] - u) * (2.0 * w.vol[j] / (hi + w.h[j]) * l);
        });
        *ai += nu * a;
    });
}

/// The smallest smoothing length, which the time step is chosen with.
pub fn min_smoothing(smoothing: &[f32]) -> f32 {
    smoothing.par_iter().copied().with_min_len(MIN_CHUNK).reduce(|| f32::INFINITY, f32::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sph::{AxisWrap, CellSort, GridGeometry};

    /// A cloud periodic in x and walled in y whose smoothing lengths span the range the law
    /// allows, sorted on the grid of an adaptive scene (cells of `H₀ / 2`).
    struct Cloud {
        geo: GridGeometry,
        sort: CellSort,
        pos: Vec<Vec2>,
        vel: Vec<Vec2>,
        vol: Vec<f32>,
        h: Vec<f32>,
        c: Vec<f32>,
        smoothing: Vec<f32>,
        omega: Vec<f32>,
        walls: Walls,
    }

    const H0: f32 = 0.1;
    const CAP: f32 = 3.0 * H0;

    fn cloud(n: usize) -> Cloud {
        let size = Vec2::new(1.3, 0.9);
        let geo = GridGeometry::new(size, H0 / 2.0, [AxisWrap::Periodic, AxisWrap::Clamp]);
        let mut state = 11u32;
        let mut rnd = || {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        let raw: Vec<(Vec2, Vec2, f32, f32, f32)> = (0..n)
            .map(|_| {
                let p = Vec2::new(rnd() * size.x, rnd() * size.y);
                let u = Vec2::new(rnd() - 0.5, rnd() - 0.5);
                // Mostly short kernels and a few long ones, so that the reach varies from cell to cell.
                let h =
                    if rnd() < 0.03 { 2.0 * H0 + rnd() * (CAP - 2.0 * H0) } else { H0 / 3.0 + rnd() * (H0 - H0 / 3.0) };
                (p, u, 0.5 + rnd(), h, 0.2 + 0.8 * rnd())
            })
            .collect();
        let pos: Vec<Vec2> = raw.iter().map(|r| r.0).collect();
        let sort = CellSort::of(&geo, &pos);
        let sorted: Vec<_> = sort.perm.iter().map(|&k| raw[k as usize]).collect();
        let h: Vec<f32> = sorted.iter().map(|r| 0.3 + 0.2 * r.2).collect();
        Cloud {
            walls: Walls { x: false, y: true, size, reach: CAP },
            pos: sorted.iter().map(|r| r.0).collect(),
            vel: sorted.iter().map(|r| r.1).collect(),
            vol: sorted.iter().map(|r| r.2 * 1e-3).collect(),
            c: h.iter().map(|h| (9.81 * h).sqrt()).collect(),
            h,
            smoothing: sorted.iter().map(|r| r.3).collect(),
            omega: sorted.iter().map(|r| r.4).collect(),
            geo,
            sort,
        }
    }

    /// The grid's pressure gather (with its per-cell reach) against every pair of the cloud
    /// and of its mirror images, found without the grid: a pair the reach missed would be off
    /// by a whole pair term, about a hundredth of a particle's sum of them.
    #[test]
    fn the_pressure_gather_finds_every_pair_either_kernel_reaches() {
        let cl = cloud(1500);
        let n = Neighbourhood { geo: &cl.geo, start: &cl.sort.start, pos: &cl.pos };
        let (mut reach_cells, mut scratch) = (Vec::new(), Vec::new());
        reach(&n, &cl.smoothing, CAP, &mut reach_cells, &mut scratch);
        for choice in KernelChoice::ALL {
            let (mut inv_h, mut scale) = (Vec::new(), Vec::new());
            derive(choice, &cl.smoothing, &cl.omega, &mut inv_h, &mut scale);
            let lengths =
                Lengths { smoothing: &cl.smoothing, inv_h: &inv_h, scale: &scale, reach: &reach_cells, h0: H0 };
            let w = Sources { n, vel: &cl.vel, h: &cl.h, vol: &cl.vol, c: &cl.c };
            let prm = PressureParams { h: H0, g: 9.81, alpha: 0.3 };
            let mut acc = vec![Vec2::ZERO; cl.pos.len()];
            pressure::<true>(&w, &lengths, &cl.walls, &prm, choice, &mut acc);
            let len = cl.walls.size.x;
            let mut pairs = 0;
            for (i, &p) in cl.pos.iter().enumerate() {
                let me = lengths.side::<true>(&w, i);
                let (mut want, mut size) = (Vec2::ZERO, 0.0f32);
                let mut add = |q: Vec2, flip: Vec2| {
                    for j in 0..cl.pos.len() {
                        let mut d = q - cl.pos[j];
                        d.x -= len * (d.x / len).round();
                        let r2 = d.length_squared();
                        if r2 >= CAP * CAP {
                            continue;
                        }
                        let d = d * flip;
                        let term = pair::<true>(
                            &prm,
                            choice,
                            me,
                            lengths.side::<true>(&w, j),
                            d,
                            r2,
                            cl.vel[i] - cl.vel[j] * flip,
                            cl.vol[j],
                        );
                        (want, size) = (want + term, size + term.length());
                        pairs += (term != Vec2::ZERO) as usize;
                    }
                };
                add(p, Vec2::ONE);
                cl.walls.for_each_image(p, &mut add);
                assert!(
                    (acc[i] - want).length() <= 1e-5 * size,
                    "{choice:?} particle {i}: {} vs {want} (terms {size})",
                    acc[i]
                );
            }
            assert!(pairs > 20 * cl.pos.len(), "{choice:?}: only {pairs} pairs");
        }
    }

    /// A still lattice reads its depth with `H = H₀` throughout, up to and across the walls.
    #[test]
    fn a_still_lattice_solves_to_h0_and_its_depth() {
        use crate::sph::{lattice_sum, AdaptiveSmoothing, KernelSet};
        let (s, depth) = (0.025f32, 0.4f32);
        // Wide enough along the periodic x for a block of the cap (12 s) not to wrap.
        let size = Vec2::new(1.0, 0.4);
        let geo = GridGeometry::new(size, 2.0 * s, [AxisWrap::Periodic, AxisWrap::Clamp]);
        let walls = Walls { x: false, y: true, size, reach: 12.0 * s };
        for choice in KernelChoice::ALL {
            let law = AdaptiveSmoothing { choice, h0: 4.0 * s, max_growth: 3.0, max_shrink: 3.0 };
            let rest_sum = lattice_sum(&KernelSet::new(choice, law.h0), glam::DVec2::splat(s as f64), 0.0) as f32;
            let a = AdaptiveParams { law, rest_sum, iterations: 30 };
            let (nx, ny) = ((size.x / s).round() as usize, (size.y / s).round() as usize);
            let pos: Vec<Vec2> =
                (0..nx * ny).map(|k| Vec2::new(((k % nx) as f32 + 0.5) * s, ((k / nx) as f32 + 0.5) * s)).collect();
            let sort = CellSort::of(&geo, &pos);
            let pos: Vec<Vec2> = sort.perm.iter().map(|&k| pos[k as usize]).collect();
            let vol = vec![depth / rest_sum; pos.len()];
            let n = Neighbourhood { geo: &geo, start: &sort.start, pos: &pos };
            // Unknown lengths (0) are solved from H₀; known ones, started a long way off, are
            // brought back by 30 Newton steps.
            for start in [0.0, 2.0 * law.h0] {
                let (mut hs, mut h, mut omega) = (vec![start; pos.len()], vec![0.0; pos.len()], vec![0.0; pos.len()]);
                let solve = Solve { iterations: 30, growth: f32::INFINITY };
                height(&n, &vol, &walls, &a, solve, &mut hs, &mut h, &mut omega);
                for i in 0..pos.len() {
                    let at = pos[i];
                    assert!(
                        (hs[i] / law.h0 - 1.0).abs() < 1e-4,
                        "{choice:?} from {start}, particle {i} at {at}: H = {}",
                        hs[i]
                    );
                    assert!(
                        (h[i] / depth - 1.0).abs() < 1e-4,
                        "{choice:?} from {start}, particle {i} at {at}: h = {}",
                        h[i]
                    );
                }
            }
        }
    }
}
