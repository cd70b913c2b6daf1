//! The reference CPU backend: every pass a parallel gather (rayon) over particles in cell
//! order, bit-identical at any thread count.

mod adaptive;
mod forces;
mod groups;
mod height;
mod integrate;
mod loads;
mod raster;
mod terrain;

use std::ops::Range;
use std::time::Instant;

use rayon::prelude::*;

use glam::{DVec2, Vec2};

use self::adaptive::Lengths;
use self::forces::{PressureParams, Sources};
use self::integrate::Signal;
use self::loads::{Adaptive, Fixed, Reactions};
use super::objects::{self, contact, Load, Object};
use super::{
    BackendInfo, DeviceError, Diagnostics, Effects, ObjectMotion, Params, ParticleRecord, Pass, Solver, SolverError,
    StepError, StepStats,
};
use crate::field::raster::Support;
use crate::field::{PointSample, RasterSpec};
use crate::scene::{Boundary, Scene, SceneError, Seeding};
use crate::sph::grid::permute;
use crate::sph::smoothing::STEP_GROWTH;
use crate::sph::{CellSort, GridGeometry, Neighbourhood, ParticleScratch, Particles, Walls};
use crate::terrain::Ground;

/// Virtual particles of all objects, sorted by cell like the water.
#[derive(Debug, Default, Clone)]
struct Virtual {
    pos: Vec<Vec2>,
    vel: Vec<Vec2>,
    vol: Vec<f32>,
    depth: Vec<f32>,
    /// `√(g · depth)`, for the artificial viscosity.
    wave: Vec<f32>,
    /// The index of the object each belongs to.
    object: Vec<u32>,
    sort: CellSort,
    scratch_vec2: Vec<Vec2>,
    scratch_f32: Vec<f32>,
    scratch_u32: Vec<u32>,
}

impl Virtual {
    /// The counting sort of the water, applied to virtual particles; those outside the domain
    /// go to the dead cell and are dropped.
    fn sort_by_cell(&mut self, geo: &GridGeometry) {
        self.sort.assign(geo, &self.pos, |x| (0.0..=geo.size.x).contains(&x.x) && (0.0..=geo.size.y).contains(&x.y));
        self.sort.count(geo.cell_count());
        self.sort.scan();
        self.sort.scatter();
        let (perm, live) = (&self.sort.perm, self.sort.live());
        permute(&mut self.pos, &mut self.scratch_vec2, perm);
        permute(&mut self.vel, &mut self.scratch_vec2, perm);
        permute(&mut self.vol, &mut self.scratch_f32, perm);
        permute(&mut self.depth, &mut self.scratch_f32, perm);
        permute(&mut self.wave, &mut self.scratch_f32, perm);
        permute(&mut self.object, &mut self.scratch_u32, perm);
        self.pos.truncate(live);
        self.vel.truncate(live);
        self.vol.truncate(live);
        self.depth.truncate(live);
        self.wave.truncate(live);
        self.object.truncate(live);
    }
}

/// Shallow Water Particles on the CPU.
#[derive(Debug, Clone)]
pub struct CpuSolver {
    params: Params,
    effects: Effects,
    plan: Vec<Pass>,
    /// The bed relative to the domain minimum, where the scene has terrain.
    ground: Option<Ground>,
    geo: GridGeometry,
    walls: Walls,
    /// Slot ranges of the cells next to walls, refreshed by each sort when there are walls.
    wall_slots: Vec<Range<usize>>,
    sort: CellSort,
    p: Particles,
    scratch: ParticleScratch,
    objects: Vec<Object>,
    /// Some object is dynamic: the object-force pass also sums the loads, which move it.
    dynamic: bool,
    virt: Virtual,
    /// `√(g h)` of the water, refreshed by the pressure pass when the artificial viscosity is on.
    wave: Vec<f32>,
    /// The grad-h factors `Ω_i` of the last height solve.
    omega: Vec<f32>,
    /// `1 / H_i` and `grad_scale(H_i) / Ω_i` (see [`Lengths`]).
    inv_h: Vec<f32>,
    scale: Vec<f32>,
    /// Per grid cell, the radius that finds every pair (see [`adaptive::reach`]).
    reach: Vec<f32>,
    /// How far the next height solve may move the smoothing lengths that are known.
    smoothing_solve: adaptive::Solve,
    /// The smallest smoothing length, for the time step: `H` unless it is adaptive.
    min_smoothing: f32,
    stats: StepStats,
    time: f64,
    outflow: f64,
    signal: Signal,
}

/// The water of `$s` (a [`CpuSolver`]) with particles `$p` as a force source and its
/// smoothing lengths: a macro, so that the passes can borrow the accelerations beside it.
macro_rules! water_sources {
    ($s:expr, $p:expr) => {{
        let w = Sources {
            n: Neighbourhood { geo: &$s.geo, start: &$s.sort.start, pos: &$p.pos },
            vel: &$p.vel,
            h: &$p.h,
            vol: &$p.vol,
            c: &$s.wave,
        };
        let lengths = Lengths {
            smoothing: &$p.smoothing,
            inv_h: &$s.inv_h,
            scale: &$s.scale,
            reach: &$s.reach,
            h0: $s.params.kernels.h,
        };
        (w, lengths)
    }};
}

impl CpuSolver {
    /// Validates and seeds `scene`, then computes heights and forces for the first step.
    pub fn new(scene: &Scene) -> Result<CpuSolver, SceneError> {
        let seeding = scene.seed()?;
        Ok(CpuSolver::from_seeding(scene, seeding))
    }

    /// A solver for `scene` starting from `seeding` (which callers may have edited, e.g. to
    /// give particles a velocity field).
    pub fn from_seeding(scene: &Scene, seeding: Seeding) -> CpuSolver {
        let params = Params::of(scene);
        let effects = Effects::of(scene);
        let (geo, walls) = (params.grid(), params.walls());
        let mut particles = seeding.particles;
        // An adaptive smoothing length carries over from a snapshot (0 where unknown); a fixed
        // one has no per-particle state.
        match params.adaptive {
            Some(_) => particles.smoothing.resize(particles.len(), 0.0),
            None => particles.smoothing.clear(),
        }
        let mut s = CpuSolver {
            plan: effects.plan(params.integrator),
            ground: scene.ground(),
            params,
            effects,
            geo,
            walls,
            wall_slots: Vec::new(),
            sort: CellSort::default(),
            p: particles,
            scratch: ParticleScratch::default(),
            dynamic: seeding.objects.iter().any(|o| o.body.is_some()),
            objects: seeding.objects.into_iter().map(Object::new).collect(),
            virt: Virtual::default(),
            wave: Vec::new(),
            omega: Vec::new(),
            inv_h: Vec::new(),
            scale: Vec::new(),
            reach: Vec::new(),
            // The first solve re-reads the heights at the lengths a snapshot carried, so that a
            // resumed solver takes the steps this one would have (unknown lengths are solved).
            smoothing_solve: adaptive::Solve { iterations: 0, growth: 1.0 },
            min_smoothing: params.kernels.h,
            stats: StepStats::default(),
            time: seeding.time,
            outflow: seeding.outflow_volume,
            signal: Signal::default(),
        };
        // Heights, forces and the signal speed of the initial state, so the first step has
        // the forces symplectic Euler integrates with.
        for pass in s.plan.clone() {
            if !matches!(pass, Pass::Integrate | Pass::Kick) {
                s.run(pass, 0.0);
            }
        }
        s
    }

    /// The step's passes, in order.
    pub fn plan(&self) -> &[Pass] {
        &self.plan
    }

    /// Raw particle state in cell order (positions relative to the domain minimum).
    pub fn state(&self) -> &Particles {
        &self.p
    }

    /// The objects' fastest point speed and largest point acceleration (0 for kinematic ones).
    fn object_signal(&self) -> (f32, f32) {
        objects::signal(&self.objects)
    }

    /// The step to take now, at most `max_dt` (see [`super::choose_dt`]).
    fn choose_dt(&self, max_dt: f64) -> Result<f64, StepError> {
        let (speed, accel) = self.object_signal();
        let (speed, accel) = (self.signal.speed.max(speed), self.signal.accel.max(accel));
        super::choose_dt(&self.params, self.min_smoothing, speed, accel, max_dt).map(f64::from).map_err(
            |(dt, number)| StepError::Unstable {
                time: self.time,
                dt: dt as f64,
                number: number as f64,
                max_cfl: self.params.max_cfl,
            },
        )
    }

    /// Runs one pass and records its time.
    fn run(&mut self, pass: Pass, dt: f64) {
        let started = Instant::now();
        let prm = self.params;
        let k = prm.kernels;
        let pressure = PressureParams::of(&prm);
        let av = self.effects.artificial_viscosity;
        match pass {
            Pass::Integrate => {
                let kick = prm.first_kick(dt);
                integrate::integrate(
                    &mut self.p.pos,
                    &mut self.p.vel,
                    &self.p.acc,
                    kick as f32,
                    dt as f32,
                    prm.size,
                    prm.boundary,
                );
            }
            Pass::ObjectMove => self.place_objects(dt),
            Pass::GridCount => {
                let geo = &self.geo;
                let open = prm.boundary.map(|b| b == Boundary::Open);
                // Particles past an open boundary go to the dead cell: removed, counted as outflow.
                self.sort.assign(geo, &self.p.pos, |x| (0..2).all(|a| !open[a] || (0.0..geo.size[a]).contains(&x[a])));
                self.sort.count(geo.cell_count());
            }
            Pass::GridScan => self.sort.scan(),
            Pass::GridScatter => {
                self.sort.scatter();
                let live = self.sort.live();
                self.outflow += self.sort.perm[live..].iter().map(|&i| self.p.vol[i as usize] as f64).sum::<f64>();
                self.p.permute_state(&self.sort.perm, live, &mut self.scratch);
                if self.effects.walls {
                    self.walls.slots(&self.geo, &self.sort.start, &mut self.wall_slots);
                }
            }
            Pass::Height => {
                let p = &mut self.p;
                let n = Neighbourhood { geo: &self.geo, start: &self.sort.start, pos: &p.pos };
                if let Some(a) = &prm.adaptive {
                    self.omega.resize(p.pos.len(), 1.0);
                    let (s, o) = (&mut p.smoothing, &mut self.omega);
                    adaptive::height(&n, &p.vol, &self.walls, a, self.smoothing_solve, s, &mut p.h, o);
                    self.smoothing_solve = adaptive::Solve { iterations: a.iterations, growth: STEP_GROWTH };
                    adaptive::reach(&n, &p.smoothing, a.law.bounds().1, &mut self.reach, &mut self.virt.scratch_f32);
                    adaptive::derive(a.law.choice, &p.smoothing, &self.omega, &mut self.inv_h, &mut self.scale);
                } else {
                    crate::with_kernels!(k, kk => height::height(&n, &p.vol, &kk, &mut p.h));
                }
            }
            Pass::WallHeight => {
                let n = Neighbourhood { geo: &self.geo, start: &self.sort.start, pos: &self.p.pos };
                crate::with_kernels!(k, kk => height::wall_height(&n, &self.p.vol, &kk, &self.walls, &self.wall_slots, &mut self.p.h));
            }
            Pass::Pressure => {
                if av {
                    let g = prm.gravity;
                    self.p.h.par_iter().map(|&h| (g * h).sqrt()).collect_into_vec(&mut self.wave);
                }
                let walls = self.walls;
                let (w, lengths, acc) = self.water_lengths();
                match (prm.adaptive, av) {
                    (Some(_), true) => adaptive::pressure::<true>(&w, &lengths, &walls, &pressure, k.choice, acc),
                    (Some(_), false) => adaptive::pressure::<false>(&w, &lengths, &walls, &pressure, k.choice, acc),
                    (None, _) => crate::with_kernels!(k, kk => if av {
                        forces::pressure::<_, true>(&w, &pressure, &kk, acc)
                    } else {
                        forces::pressure::<_, false>(&w, &pressure, &kk, acc)
                    }),
                }
            }
            Pass::WallPressure => {
                let (walls, slots) = (self.walls, std::mem::take(&mut self.wall_slots));
                let (w, acc) = self.water();
                crate::with_kernels!(k, kk => if av {
                    forces::wall_pressure::<_, true>(&w, &walls, &slots, &pressure, &kk, acc)
                } else {
                    forces::wall_pressure::<_, false>(&w, &walls, &slots, &pressure, &kk, acc)
                });
                self.wall_slots = slots;
            }
            Pass::Viscosity => {
                let (w, lengths, acc) = self.water_lengths();
                match prm.adaptive {
                    Some(_) => adaptive::viscosity(&w, &lengths, k.choice, prm.viscosity, acc),
                    None => forces::viscosity(&w, &k, prm.viscosity, acc),
                }
            }
            Pass::ObjectGrid => self.virt.sort_by_cell(&self.geo),
            Pass::ObjectForce => {
                let mut acc = std::mem::take(&mut self.p.acc);
                if self.dynamic {
                    let mut loads = vec![Load::default(); self.objects.len()];
                    self.object_force(Some(&mut acc), Some(&mut loads));
                    self.objects.iter_mut().zip(loads).for_each(|(o, load)| o.load = load);
                } else {
                    self.object_force(Some(&mut acc), None);
                }
                self.p.acc = acc;
            }
            Pass::Terrain => {
                let ground = self.ground.as_ref().expect("the plan has terrain");
                let walls = prm.boundary.map(|b| b == Boundary::Wall);
                let reach = terrain::Reach { h: k.h, smoothing: &self.p.smoothing, size: prm.size, walls };
                terrain::bed_slope(ground, &self.p.pos, reach, prm.gravity, &mut self.p.acc);
            }
            Pass::Kick => {
                integrate::kick(&mut self.p.vel, &self.p.acc, (0.5 * dt) as f32);
                self.objects.iter_mut().for_each(|o| o.kick(0.5 * dt));
            }
            Pass::TimeStep => {
                self.signal = integrate::signal(&self.p.vel, &self.p.acc, &self.p.h, prm.gravity);
                if prm.adaptive.is_some() {
                    self.min_smoothing = adaptive::min_smoothing(&self.p.smoothing);
                }
            }
            Pass::Raster => unreachable!("the raster is not a step pass"),
        }
        self.stats.record(pass, started.elapsed());
    }

    /// The water as a force source, and its accelerations to write.
    fn water(&mut self) -> (Sources<'_>, &mut [Vec2]) {
        let (w, _, acc) = self.water_lengths();
        (w, acc)
    }

    /// The water as a force source and its smoothing lengths (empty unless adaptive).
    fn water_sources(&self) -> (Sources<'_>, Lengths<'_>) {
        water_sources!(self, self.p)
    }

    /// [`water`](Self::water) with its smoothing lengths (empty unless adaptive).
    fn water_lengths(&mut self) -> (Sources<'_>, Lengths<'_>, &mut [Vec2]) {
        let p = &mut self.p;
        let (w, lengths) = water_sources!(self, p);
        (w, lengths, &mut p.acc)
    }

    /// The kernels the raster and samples read the particles with.
    fn support(&self) -> Support<'_> {
        self.params.raster_support(&self.p.smoothing, &self.reach)
    }

    /// Advances the objects by `dt` (a dynamic one kicked by its load as the integrator
    /// kicks the water), resolves the dynamic ones' contacts, moves water out of them, and
    /// lays out their virtual particles (unsorted).
    fn place_objects(&mut self, dt: f64) {
        let kick = self.params.first_kick(dt);
        let periodic = self.params.boundary.map(|b| b == Boundary::Periodic);
        let size = self.params.size.as_dvec2();
        let walls = contact::Walls::of(&self.params);
        objects::advance_all(&mut self.objects, kick, dt, self.dynamic, &walls, self.params.origin, size);
        if self.dynamic {
            let p = &mut self.p;
            let water = contact::Water {
                geo: &self.geo,
                start: &self.sort.start,
                pos: &mut p.pos,
                vel: &mut p.vel,
                vol: &p.vol,
                origin: self.params.origin,
            };
            contact::push_water_out(&mut self.objects, water);
        }
        let origin = self.params.origin;
        let v = &mut self.virt;
        v.pos.clear();
        v.vel.clear();
        v.vol.clear();
        v.depth.clear();
        v.wave.clear();
        v.object.clear();
        let g = self.params.gravity;
        let size = size.as_vec2();
        for (index, o) in self.objects.iter().enumerate() {
            // A dynamic object's particles past a periodic seam are its part across it (a
            // kinematic one's are dropped, as in the paper's scenes).
            let wraps = periodic.map(|p| p && o.body().is_some());
            o.for_each_point(origin, |mut x, u| {
                for axis in (0..2).filter(|&a| wraps[a]) {
                    x[axis] = x[axis].rem_euclid(size[axis]);
                }
                v.pos.push(x);
                v.vel.push(u);
                v.vol.push(o.seed.volume);
                v.depth.push(o.seed.depth);
                v.wave.push((g * o.seed.depth).sqrt());
                v.object.push(index as u32);
            });
        }
    }

    /// The water and the objects' virtual particles as force sources, and the smoothing
    /// lengths: what the object-force pass and the loads read.
    fn object_sources(&self) -> (Sources<'_>, Sources<'_>, Lengths<'_>) {
        let v = &self.virt;
        let virt = Sources {
            n: Neighbourhood { geo: &self.geo, start: &v.sort.start, pos: &v.pos },
            vel: &v.vel,
            h: &v.depth,
            vol: &v.vol,
            c: &v.wave,
        };
        let (water, lengths) = self.water_sources();
        (water, virt, lengths)
    }

    /// Adds the objects' pressure on the water to `acc` where given (the object-force pass), and where
    /// `loads` is given writes the water's force and torque on each object into it, from the
    /// same visit of the pairs (see [`loads`]): the reactions `−ρ V_i a_ij` of the pair terms
    /// (equal and opposite), the torque about the object's centroid at the virtual particle,
    /// summed in f64 in an order that no thread count changes.
    fn object_force(&self, acc: Option<&mut [Vec2]>, loads: Option<&mut [Load]>) {
        if self.virt.pos.is_empty() {
            loads.into_iter().for_each(|l| l.fill(Load::default()));
            return;
        }
        let (water, virt, lengths) = self.object_sources();
        let (k, prm) = (&self.params.kernels, &self.params);
        let pressure = PressureParams::of(prm);
        let centres: Vec<DVec2> = self.objects.iter().map(|o| o.motion.position - prm.origin).collect();
        let periods: Vec<[f64; 2]> = self.objects.iter().map(|o| o.periods(prm.boundary, prm.size)).collect();
        let reactions = loads.map(|out| Reactions {
            vol: &self.p.vol,
            object: &self.virt.object,
            at: &self.virt.pos,
            centres: &centres,
            periods: &periods,
            start: &self.sort.start,
            out,
        });
        let (w, v, c, choice) = (&water, &virt, &pressure, k.choice);
        match (prm.adaptive, self.effects.artificial_viscosity) {
            (Some(_), true) => loads::force_and_loads(
                &Adaptive::<true> { water: w, lengths: &lengths, virt: v, pressure: c, choice },
                acc,
                reactions,
            ),
            (Some(_), false) => loads::force_and_loads(
                &Adaptive::<false> { water: w, lengths: &lengths, virt: v, pressure: c, choice },
                acc,
                reactions,
            ),
            (None, av) => crate::with_kernels!(k, kk => if av {
                loads::force_and_loads(&Fixed::<_, true> { water: w, virt: v, pressure: c, kernels: &kk }, acc, reactions)
            } else {
                loads::force_and_loads(&Fixed::<_, false> { water: w, virt: v, pressure: c, kernels: &kk }, acc, reactions)
            }),
        }
    }

    /// The water's force and torque on each object in the current state (see
    /// [`object_force`](Self::object_force)).
    fn loads(&self) -> Vec<Load> {
        let mut loads = vec![Load::default(); self.objects.len()];
        self.object_force(None, Some(&mut loads));
        loads
    }

    /// Gives each object the load of the current state, for a dynamic one's next kick.
    fn refresh_loads(&mut self) {
        let loads = self.loads();
        for (o, load) in self.objects.iter_mut().zip(loads) {
            o.load = load;
        }
    }
}

impl Solver for CpuSolver {
    fn backend(&self) -> BackendInfo {
        BackendInfo {
            backend: "cpu",
            adapter: format!("{} threads", rayon::current_num_threads()),
            adapter_type: "cpu",
        }
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn step(&mut self, max_dt: f64) -> Result<f64, StepError> {
        let dt = self.choose_dt(max_dt)?;
        if dt.is_nan() || dt <= 0.0 {
            return Ok(0.0);
        }
        // The passes run on a pool thread: each parallel pass then forks from inside the pool
        // instead of waking a worker from this thread and sleeping until it is done, which
        // costs two context switches per pass (about a tenth of a millisecond each here).
        rayon::scope(|_| {
            for i in 0..self.plan.len() {
                self.run(self.plan[i], dt);
            }
        });
        self.time += dt;
        self.stats.record_step(dt);
        if !self.signal.finite {
            return Err(StepError::NonFinite { quantity: "velocity, acceleration or height", step: self.stats.steps });
        }
        Ok(dt)
    }

    fn particles(&self) -> Result<Vec<ParticleRecord>, DeviceError> {
        let o = self.params.origin;
        let mut out: Vec<(u32, ParticleRecord)> = (0..self.p.len())
            .map(|i| {
                let (x, u) = (self.p.pos[i], self.p.vel[i]);
                let world = o + x.as_dvec2();
                (self.p.id[i], [world.x as f32, world.y as f32, self.p.h[i], u.x, u.y])
            })
            .collect();
        out.sort_unstable_by_key(|r| r.0);
        Ok(out.into_iter().map(|r| r.1).collect())
    }

    fn raster_into(&mut self, spec: &RasterSpec, out: &mut [f32]) -> Result<(), DeviceError> {
        let started = Instant::now();
        let n = Neighbourhood { geo: &self.geo, start: &self.sort.start, pos: &self.p.pos };
        let (p, k, origin) = (&self.p, &self.params.kernels, self.params.origin);
        match self.support() {
            Support::Fixed(_) => {
                crate::with_kernels!(k, kk => raster::raster_into(&n, &p.vol, &p.h, &kk, &self.walls, origin, spec, out))
            }
            support => raster::raster_per_particle(&n, &p.vol, &p.h, &support, &self.walls, origin, spec, out),
        }
        if let Some(g) = &mut self.ground {
            g.onto(spec, out);
        }
        self.stats.record(Pass::Raster, started.elapsed());
        Ok(())
    }

    fn sample(&mut self, points: &[DVec2]) -> Result<Vec<PointSample>, StepError> {
        let n = Neighbourhood { geo: &self.geo, start: &self.sort.start, pos: &self.p.pos };
        let p = &self.p;
        Ok(crate::field::raster::sample(
            &n,
            &p.vol,
            &p.h,
            &p.vel,
            &self.support(),
            &self.walls,
            self.ground.as_ref().map(|g| &g.bed),
            self.params.origin,
            points,
        ))
    }

    fn snapshot(&self) -> Result<Seeding, StepError> {
        Ok(Seeding {
            particles: self.p.clone(),
            objects: self.objects.iter().map(Object::current_seed).collect(),
            time: self.time,
            outflow_volume: self.outflow,
        })
    }

    fn diagnostics(&self) -> Result<Diagnostics, DeviceError> {
        let p = &self.p;
        let d = Diagnostics::of(&p.vel, &p.h, &p.vol, self.params.gravity, self.outflow);
        Ok(d.with_bed(self.ground.as_ref().map(|g| &g.bed), &p.pos, &p.vol, self.params.gravity))
    }

    fn stats(&self) -> &StepStats {
        &self.stats
    }

    fn effects(&self) -> Effects {
        self.effects
    }

    fn object_count(&self) -> usize {
        self.objects.len()
    }

    fn object_motion(&self, index: usize) -> Result<ObjectMotion, SolverError> {
        objects::motion(&self.objects, index)
    }

    /// The virtual particles are laid out at the new pose at once (the next step lays them out
    /// again from it, so the step is the same), so that the loads of the state between steps
    /// are those at the pose the caller set, as the GPU's are.
    fn set_object_motion(&mut self, index: usize, motion: ObjectMotion) -> Result<(), SolverError> {
        objects::set_motion(&mut self.objects, index, motion)?;
        if self.effects.objects {
            self.place_objects(0.0);
            self.virt.sort_by_cell(&self.geo);
            if self.dynamic {
                self.refresh_loads();
            }
        }
        Ok(())
    }

    fn apply_impulse(&mut self, index: usize, impulse: DVec2, at: DVec2) -> Result<(), SolverError> {
        objects::apply_impulse(&mut self.objects, index, impulse, at)
    }

    fn object_loads(&mut self) -> Result<Vec<Load>, StepError> {
        Ok(self.loads())
    }

    fn ground(&mut self) -> Option<&mut Ground> {
        self.ground.as_mut()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The loads are the water's pair forces taken back: `−Σ ρ V_i a_i` over what the
    /// object-force pass gives the water, and the torque `−Σ (x_i − c) × ρ V_i a_i` (each pair
    /// force lies along `x_i − x_j`, so the lever arm of the water particle and of the virtual one
    /// give the same torque), with a fixed and an adaptive `H`, with and without the artificial
    /// viscosity, for a boat that moves and turns. The pass sums each particle's terms in f32,
    /// the loads in f64: they agree to that rounding, `32 ε Σ ρ V_i |a_i|`.
    #[test]
    fn loads_are_equal_and_opposite_to_the_forces_on_the_water() {
        use crate::sph::Smoothing;
        for (smoothing, alpha) in [(Smoothing::Fixed, 0.1), (Smoothing::Fixed, 0.0), (Smoothing::Adaptive, 0.1)] {
            let mut scene = crate::scene::preset("pond-boat").unwrap().scene().unwrap();
            scene.solver.smoothing = smoothing;
            scene.solver.artificial_viscosity = alpha;
            scene.object[0].angular_velocity = 1.5;
            let mut s = CpuSolver::new(&scene).unwrap();
            s.run_steps(20).unwrap();
            let mut acc = vec![Vec2::ZERO; s.p.pos.len()];
            s.object_force(Some(&mut acc), None);
            let centre = s.objects[0].motion.position - s.params.origin;
            let (mut force, mut torque, mut scale) = (DVec2::ZERO, 0.0, 0.0);
            for ((a, v), x) in acc.iter().zip(&s.p.vol).zip(&s.p.pos) {
                let f = objects::WATER_DENSITY * *v as f64 * a.as_dvec2();
                force -= f;
                torque -= (x.as_dvec2() - centre).perp_dot(f);
                scale += f.length() * (1.0 + (x.as_dvec2() - centre).length());
            }
            let load = s.loads()[0];
            let bound = 32.0 * f32::EPSILON as f64 * scale;
            println!("{smoothing:?} α {alpha}: force {:?} N, torque {:.4} N·m; off by {:.1e} N, {:.1e} N·m (bound {bound:.1e})",
                load.force, load.torque, (load.force - force).length(), (load.torque - torque).abs());
            assert!(load.force.length() > 10.0, "a moving boat feels the water: {load:?}");
            assert!((load.force - force).length() < bound, "{smoothing:?} α {alpha}: {load:?} against {force}");
            assert!((load.torque - torque).abs() < bound, "{smoothing:?} α {alpha}: {load:?} against {torque}");
        }
    }

    /// A dynamic scene resumed from a snapshot takes the steps the original takes, to the bit:
    /// the loads a dynamic object's next kick uses are recomputed from the same state.
    #[test]
    fn a_resumed_dynamic_scene_takes_the_same_steps() {
        let scene = crate::scene::preset("barrels").unwrap().scene().unwrap();
        let mut a = CpuSolver::new(&scene).unwrap();
        a.run_steps(20).unwrap();
        let mut b = CpuSolver::from_seeding(&scene, a.snapshot().unwrap());
        a.run_steps(20).unwrap();
        b.run_steps(20).unwrap();
        assert_eq!(a.particles().unwrap(), b.particles().unwrap());
        assert_eq!(a.time, b.time);
        for k in 0..a.object_count() {
            assert_eq!(a.object_motion(k).unwrap(), b.object_motion(k).unwrap(), "object {k}");
        }
        assert!(a.object_motion(1).unwrap().velocity.x > 0.05, "the current carries the barrel");
    }

    /// The loads read only the live water: after water leaves through an open boundary (the
    /// dead particles are gone from the state), the pass and the loads of a kinematic and a
    /// dynamic object run, and agree with the pass's reactions.
    #[test]
    fn loads_after_outflow_read_only_the_live_water() {
        let scene = crate::scene::Scene::from_toml(
            "[domain]\nmin = [0.0, 0.0]\nmax = [2.0, 0.6]\nboundary_x = \"open\"\n[solver]\nspacing = 0.04\n\
             [[water]]\nrect = { min = [0.0, 0.0], max = [2.0, 0.6] }\ndepth = 0.2\nvelocity = [2.0, 0.0]\n\
             [[object]]\ncircle = { center = [1.0, 0.3], radius = 0.1 }\n\
             [[object]]\ncircle = { center = [0.5, 0.3], radius = 0.1 }\ndynamic = true\nmass = 3.0\n",
        )
        .unwrap();
        let mut s = CpuSolver::new(&scene).unwrap();
        s.advance_to(0.3, &mut |_| {}).unwrap();
        assert!(s.outflow > 0.0, "no water left");
        let loads = s.object_loads().unwrap();
        assert!(loads.iter().all(|l| l.force.is_finite() && l.torque.is_finite()), "{loads:?}");
        assert!(loads[0].force.x > 1.0, "the stream pushes the held disc: {loads:?}");
    }

    /// An impulse that would make a motion not finite (a lever arm of 1e306 m turns a finite
    /// impulse into an infinite torque, and `inf − inf` into NaN) is refused, the motion kept.
    #[test]
    fn an_impulse_that_would_make_the_motion_not_finite_is_refused() {
        let mut s = CpuSolver::new(&crate::scene::preset("barrels").unwrap().scene().unwrap()).unwrap();
        let before = s.object_motion(1).unwrap();
        let far = DVec2::splat(1e306);
        let r = s.apply_impulse(1, DVec2::splat(1e3), far);
        assert!(matches!(r, Err(SolverError::TooFast { .. })), "{r:?}");
        assert_eq!(s.object_motion(1).unwrap(), before);
        assert!(matches!(s.apply_impulse(0, DVec2::X, before.position), Err(SolverError::Kinematic { index: 0 })));
        s.apply_impulse(1, DVec2::new(4.5, 0.0), before.position).unwrap();
        assert!(
            (s.object_motion(1).unwrap().velocity.x - (before.velocity.x + 4.5 / s.objects[1].body().unwrap().mass))
                .abs()
                < 1e-12
        );
    }
}
