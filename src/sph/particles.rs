//! Particle storage, structure of arrays, kept in cell order by the neighbour sort.

use glam::Vec2;

use rayon::prelude::*;

use super::grid::permute;

/// The state of every water particle, one array per quantity.
///
/// Positions are relative to the domain's minimum corner, so that f32 keeps its resolution in
/// domains far from the world origin. `id` is stable across sorts and removals: it is what
/// outputs are ordered by.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Particles {
    /// Position relative to the domain minimum, m.
    pub pos: Vec<Vec2>,
    /// Velocity, m/s.
    pub vel: Vec<Vec2>,
    /// Acceleration from the last force evaluation, m/s².
    pub acc: Vec<Vec2>,
    /// Water height at the particle (eq. 13), m.
    pub h: Vec<f32>,
    /// Constant particle volume `V_j`, m³.
    pub vol: Vec<f32>,
    /// Stable identity.
    pub id: Vec<u32>,
    /// Each particle's own smoothing length where the scene's is adaptive, m: the state a
    /// snapshot must carry for a resumed solver to take the same steps. 0 for a particle whose
    /// length is not known yet (just seeded); empty where the smoothing length is fixed.
    pub smoothing: Vec<f32>,
}

/// Scratch arrays for [`Particles::permute`], kept to avoid reallocating every step.
#[derive(Debug, Default, Clone)]
pub struct ParticleScratch {
    pos: Vec<Vec2>,
    vel: Vec<Vec2>,
    f32s: Vec<f32>,
    u32s: Vec<u32>,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Appends one particle at rest height zero and no acceleration.
    pub fn push(&mut self, pos: Vec2, vel: Vec2, vol: f32, id: u32) {
        self.pos.push(pos);
        self.vel.push(vel);
        self.acc.push(Vec2::ZERO);
        self.h.push(0.0);
        self.vol.push(vol);
        self.id.push(id);
        if !self.smoothing.is_empty() {
            self.smoothing.push(0.0);
        }
    }

    /// Appends every particle of `other` (the smoothing lengths either side does not know
    /// are 0).
    pub fn append(&mut self, other: Particles) {
        if !(self.smoothing.is_empty() && other.smoothing.is_empty()) {
            self.smoothing.resize(self.len(), 0.0);
            let mut theirs = other.smoothing;
            theirs.resize(other.pos.len(), 0.0);
            self.smoothing.extend(theirs);
        }
        self.pos.extend(other.pos);
        self.vel.extend(other.vel);
        self.acc.extend(other.acc);
        self.h.extend(other.h);
        self.vol.extend(other.vol);
        self.id.extend(other.id);
    }

    /// Reorders every array so that slot `k` holds old particle `perm[k]`, then keeps the
    /// first `keep` (the sort puts removed particles last).
    pub fn permute(&mut self, perm: &[u32], keep: usize, s: &mut ParticleScratch) {
        permute(&mut self.acc, &mut s.pos, perm);
        permute(&mut self.h, &mut s.f32s, perm);
        self.permute_state(perm, keep, s);
    }

    /// [`permute`](Self::permute) for the neighbour sort of a step: only the state that
    /// carries over (position, velocity, volume, identity, and an adaptive smoothing length,
    /// the next solve's starting point) moves, gathered in one parallel pass. Heights and accelerations are recomputed from it by the height and pressure
    /// passes that follow the sort before anything reads them, so they are only truncated:
    /// reordering them would be a third of the sort's memory traffic for values about to be
    /// overwritten.
    pub fn permute_state(&mut self, perm: &[u32], keep: usize, s: &mut ParticleScratch) {
        let n = perm.len();
        for v in [&mut s.pos, &mut s.vel] {
            v.resize(n, Vec2::ZERO);
        }
        s.f32s.resize(n, 0.0);
        s.u32s.resize(n, 0);
        (&mut s.pos[..], &mut s.vel[..], &mut s.f32s[..], &mut s.u32s[..], perm)
            .into_par_iter()
            .with_min_len(4096)
            .for_each(|(x, u, v, id, &k)| {
                let k = k as usize;
                (*x, *u, *v, *id) = (self.pos[k], self.vel[k], self.vol[k], self.id[k]);
            });
        std::mem::swap(&mut self.pos, &mut s.pos);
        std::mem::swap(&mut self.vel, &mut s.vel);
        std::mem::swap(&mut self.vol, &mut s.f32s);
        std::mem::swap(&mut self.id, &mut s.u32s);
        if !self.smoothing.is_empty() {
            permute(&mut self.smoothing, &mut s.f32s, perm);
        }
        self.truncate(keep);
    }

    fn truncate(&mut self, n: usize) {
        self.pos.truncate(n);
        self.vel.truncate(n);
        self.acc.truncate(n);
        self.h.truncate(n);
        self.vol.truncate(n);
        self.id.truncate(n);
        self.smoothing.truncate(n);
    }
}
