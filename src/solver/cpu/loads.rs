//! The object-force pass and the objects' loads in one visit of the water–object pairs.
//!
//! The pass gives each water particle `i` the pair terms `a_ij` of the virtual particles `j`
//! near it; a dynamic object needs back their reactions `−ρ V_i a_ij` (equal and opposite,
//! so that water and bodies together conserve momentum), and every object reports them. Both
//! come from the same visit, so a dynamic scene runs no second neighbour pass.
//!
//! The reactions are summed in f64 per group of [`CELLS_PER_GROUP`] grid cells, in the water's
//! order within a group, and the groups' sums in cell order: the same at any thread count,
//! and the same for any subset of the water that holds every particle with a pair, since the
//! groups are cells, not particle counts. (The GPU gathers the same reactions from the virtual
//! particles' side: `shaders/object_loads.wgsl`.)

use glam::{DVec2, Vec2};
use rayon::prelude::*;

use super::adaptive::{self, Lengths};
use super::forces::{self, PressureParams, Sources};
use super::height::MIN_CHUNK;
use crate::par::Leaves;
use crate::solver::objects::{image_shift, Load, WATER_DENSITY};
use crate::sph::{KernelChoice, PairKernel};

/// Grid cells per group of the reactions' partial sums.
pub const CELLS_PER_GROUP: usize = 64;

/// One water particle's pairs with the virtual particles: `visit(i, f)` calls `f(j, a_ij)`
/// in a fixed order. Implemented for the fixed and the adaptive smoothing length, with and
/// without the artificial viscosity, so that one pass serves all four.
pub trait ObjectPairs: Sync {
    /// Calls `f(j, a)` for each virtual particle `j` near water particle `i`.
    fn visit(&self, i: usize, f: impl FnMut(usize, Vec2));
}

/// The pairs with a fixed `H` ([`forces::object_pairs`]).
pub struct Fixed<'a, K, const AV: bool> {
    /// The water.
    pub water: &'a Sources<'a>,
    /// The virtual particles.
    pub virt: &'a Sources<'a>,
    /// The pressure's constants.
    pub pressure: &'a PressureParams,
    /// The kernels.
    pub kernels: &'a K,
}

impl<K: PairKernel + Sync, const AV: bool> ObjectPairs for Fixed<'_, K, AV> {
    #[inline(always)]
    fn visit(&self, i: usize, f: impl FnMut(usize, Vec2)) {
        forces::object_pairs::<K, AV>(self.water, self.virt, self.pressure, self.kernels, i, f);
    }
}

/// The pairs with an adaptive `H` ([`adaptive::object_pairs`]).
pub struct Adaptive<'a, const AV: bool> {
    /// The water.
    pub water: &'a Sources<'a>,
    /// Its smoothing lengths.
    pub lengths: &'a Lengths<'a>,
    /// The virtual particles.
    pub virt: &'a Sources<'a>,
    /// The pressure's constants.
    pub pressure: &'a PressureParams,
    /// The kernel.
    pub choice: KernelChoice,
}

impl<const AV: bool> ObjectPairs for Adaptive<'_, AV> {
    #[inline(always)]
    fn visit(&self, i: usize, f: impl FnMut(usize, Vec2)) {
        adaptive::object_pairs::<AV>(self.water, self.lengths, self.virt, self.pressure, self.choice, i, f);
    }
}

/// What the reactions are summed from and into.
pub struct Reactions<'a> {
    /// Water volumes, m³.
    pub vol: &'a [f32],
    /// The object of each virtual particle.
    pub object: &'a [u32],
    /// Virtual particle positions (relative to the domain minimum).
    pub at: &'a [Vec2],
    /// Object centroids, in the same frame.
    pub centres: &'a [DVec2],
    /// Per object, the period of each axis its particles wrap across (0 where they do not):
    /// a lever arm is taken to the particle's image nearest the centroid.
    pub periods: &'a [[f64; 2]],
    /// Cell `c` holds water slots `start[c]..start[c + 1]`.
    pub start: &'a [u32],
    /// One load per object, overwritten.
    pub out: &'a mut [Load],
}

/// Adds each water particle's pair terms to `acc` (where given), and where `reactions` is given
/// writes the objects' loads: the pass of the step and the loads of the state are this one
/// visit, and the loads alone (a kinematic scene's, asked for between steps) write no `acc`.
pub fn force_and_loads<P: ObjectPairs>(pairs: &P, acc: Option<&mut [Vec2]>, reactions: Option<Reactions>) {
    let Some(r) = reactions else {
        let Some(acc) = acc else { return };
        acc.par_iter_mut().enumerate().with_min_len(MIN_CHUNK).leaves().for_each(|(i, ai)| {
            let mut a = Vec2::ZERO;
            pairs.visit(i, |_, t| a += t);
            *ai += a;
        });
        return;
    };
    // The water's slots in groups of cells, each with its part of `acc`. (`start` has the live
    // cells', the dead cell's and the end's entries; the dead are gone from `acc`.)
    let cells = r.start.len() - 2;
    let mut groups = Vec::with_capacity(cells.div_ceil(CELLS_PER_GROUP));
    let mut rest = acc.map(|a| &mut a[..r.start[cells] as usize]);
    for c in (0..cells).step_by(CELLS_PER_GROUP) {
        let (lo, hi) = (r.start[c] as usize, r.start[(c + CELLS_PER_GROUP).min(cells)] as usize);
        let group = match rest.take() {
            Some(all) => {
                let (group, tail) = all.split_at_mut(hi - lo);
                rest = Some(tail);
                Some(group)
            }
            None => None,
        };
        groups.push((lo, hi, group));
    }
    let objects = r.out.len();
    let (vol, object, at, centres, periods) = (r.vol, r.object, r.at, r.centres, r.periods);
    let lever = |j: usize, o: usize| {
        let d = at[j].as_dvec2() - centres[o];
        d + image_shift(d, periods[o])
    };
    let parts: Vec<Option<Vec<Load>>> = groups
        .into_par_iter()
        .map(|(lo, hi, mut group)| {
            let mut part: Option<Vec<Load>> = None;
            for i in lo..hi {
                let mut a = Vec2::ZERO;
                pairs.visit(i, |j, t| {
                    a += t;
                    let f = -(WATER_DENSITY * vol[i] as f64) * t.as_dvec2();
                    let (o, loads) = (object[j] as usize, part.get_or_insert_with(|| vec![Load::default(); objects]));
                    loads[o].force += f;
                    loads[o].torque += lever(j, o).perp_dot(f);
                });
                if let Some(group) = group.as_deref_mut() {
                    group[i - lo] += a;
                }
            }
            part
        })
        .collect();
    r.out.fill(Load::default());
    for part in parts.into_iter().flatten() {
        for (total, p) in r.out.iter_mut().zip(part) {
            total.force += p.force;
            total.torque += p.torque;
        }
    }
}
