//! How a worker answers each [`Command`]: the edits and queries of its world, the budget
//! accounting that goes with spawning and removing water, and `Step`.

use std::sync::Arc;
use std::time::Instant;

use super::{Command, Controlled, Mode, Reply, Stepped, TerrainEditing, Worker};
use crate::field::next_due;
use crate::scene::{ObjectSpec, WaterBody};
use crate::service::budget::{check_terrain_cells, Held};
use crate::service::error::{Halt, ServiceError};
use crate::service::frames::{self, ObjectFrame, ObjectSubscription, Slot, Subscription};
use crate::service::request::{self, Amount, MAX_STEP_STEPS};
use crate::snapshot::{RunState, Snapshot};
use crate::solver::{SolverError, StepError};
use crate::sph::Particles;
use crate::world::WorldError;

impl Worker {
    pub(super) fn handle(&mut self, command: Command) {
        match command {
            Command::Spawn(body, fresh, held, reply) => {
                let _ = reply.send(self.spawn(*body, fresh, held));
            }
            Command::RemoveBody(id, reply) => {
                let r = self.world.remove_body(id);
                let r = self.edited(r).map(|n| {
                    self.give_back(n as u64);
                    n as u64
                });
                let _ = reply.send(r);
            }
            Command::AddObject(spec, reply) => {
                let _ = reply.send(self.add_object(spec));
            }
            Command::RemoveObject(id, reply) => {
                let before = self.world.virtual_particles();
                let r = self.world.remove_object(id);
                let r = self.edited(r).map(|()| self.give_back((before - self.world.virtual_particles()) as u64));
                let _ = reply.send(r);
            }
            Command::Move(id, motion, reply) => {
                let r = self.world.move_object(id, motion);
                let r = self.edited(r).map(|()| self.world.solver().time());
                let _ = reply.send(r);
            }
            Command::Impulse(id, impulse, at, reply) => {
                let r = self.world.apply_impulse(id, impulse, at).map(|m| (self.world.solver().time(), m));
                let _ = reply.send(r.map_err(ServiceError::from));
            }
            Command::Control(mode, factor, reply) => {
                if let Some(f) = factor {
                    self.factor = f;
                }
                if let Some(m) = mode {
                    if m == Mode::RealTime {
                        self.error.clear();
                    }
                    self.mode = m;
                }
                self.reanchor();
                let time = self.world.solver().time();
                let _ = reply.send(Ok(Controlled { mode: self.mode, factor: self.factor, time }));
            }
            Command::Step(amount, reply) => {
                let r = self.step_request(amount, &reply);
                let _ = reply.send(r);
            }
            Command::Subscribe(spec, reply) => {
                let slot = Arc::new(Slot::default());
                let time = self.world.solver().time();
                // The first frame at once (a late joiner needs no other), then on the rate's grid.
                let mut first = [Subscription { spec, slot: slot.clone(), sequence: 0, due: time }];
                let solver = self.world.solver_mut();
                self.encoder.publish_due(&mut first, time, |spec| solver.raster_later(spec));
                let [mut sub] = first;
                sub.due = next_due(time, spec.rate);
                self.subs.push(sub);
                let _ = reply.send(Ok(slot));
            }
            Command::SubscribeObjects(rate, reply) => {
                let slot = Arc::new(Slot::<ObjectFrame>::default());
                let time = self.world.solver().time();
                // As a height-field stream: the first frame at once, then on the rate's grid.
                let mut first = [ObjectSubscription { rate, slot: slot.clone(), sequence: 0, due: time }];
                let world = &mut self.world;
                let r = frames::publish_objects(&mut first, &self.id, time, || world.objects_at());
                let [sub] = first;
                let answer = self.stepped(r).map(|_| slot);
                if answer.is_ok() {
                    self.object_subs.push(sub);
                }
                let _ = reply.send(answer);
            }
            Command::Sample(points, reply) => {
                let time = self.world.solver().time();
                let r = self.world.solver_mut().sample(&points);
                let _ = reply.send(self.stepped(r).map(|s| (time, s)));
            }
            Command::Info(reply) => {
                let _ = reply.send(Ok(self.info()));
            }
            Command::Stats(reply) => {
                // A scrape that gave up waiting costs the scene nothing more.
                if !reply.is_closed() {
                    let r = self.stats().map_err(|e| self.device_failed(e));
                    let _ = reply.send(r);
                }
            }
            Command::EnableShm(spec, rate, reply) => {
                let _ = reply.send(self.enable_shm(spec, rate));
            }
            Command::DisableShm(reply) => {
                let r = self.shm.close().map_err(|e| self.device_failed(e));
                let _ = reply.send(r);
            }
            Command::SetTerrain(keys, reply) => {
                let r = self.world.set_terrain(*keys);
                let _ = reply.send(self.terrain_changed(r));
            }
            Command::EditTerrain(e, reply) => {
                let _ = reply.send(self.edit_terrain(*e));
            }
            Command::Save(reply) => {
                // Nobody waits for it (the request is gone): no copy of the particles is made.
                if !reply.is_closed() {
                    let r = self.save();
                    let _ = reply.send(r);
                }
            }
            Command::Shutdown => unreachable!("handled by the loop"),
        }
    }

    /// The world's snapshot with what this worker knows of its run. A real-time scene saves the
    /// time it has reached (the wall clock's target is this daemon's, not the restorer's).
    pub(super) fn save(&mut self) -> Result<Box<Snapshot>, ServiceError> {
        let r = self.world.save();
        let mut snapshot = Box::new(self.edited(r)?);
        let name = self.summary.lock().expect("summary lock").name.clone();
        snapshot.run =
            RunState { name, mode: self.mode, real_time_factor: self.factor, requested_time: self.requested };
        Ok(snapshot)
    }

    /// Gives `n` of the scene's particles back to the daemon's budget.
    fn give_back(&mut self, n: u64) {
        let n = n.min(self.reserved);
        self.budget.release(n);
        self.reserved -= n;
    }

    /// Refuses one more body or object past `limits.max_bodies`.
    fn room_for_a_body(&self) -> Result<(), ServiceError> {
        let n = self.world.bodies().len() + self.world.objects().count() + 1;
        Ok(request::bodies(n, self.max_bodies)?)
    }

    /// Adds a body seeded off this thread, whose estimated particles `held` reserves in the
    /// daemon's budget: the reservation is trimmed to what joined (or grown, should a polygon
    /// that crosses itself have seeded more); over the budget, the spawn is undone exactly.
    fn spawn(&mut self, body: WaterBody, fresh: Particles, mut held: Held) -> Result<(u64, u64), ServiceError> {
        self.room_for_a_body()?;
        // Particles that left through open boundaries give their budget back first. What the
        // device holds must be read for that: a failed read leaves the reservation as it is.
        let water = self.world.solver().diagnostics().map_err(|e| self.device_failed(e))?.particles;
        let live = (water + self.world.virtual_particles()) as u64;
        if live < self.reserved {
            self.give_back(self.reserved - live);
        }
        let r = self.world.join_body(body, fresh);
        let (id, added) = self.edited(r)?;
        let added = added as u64;
        if let Err(e) = held.resize(added) {
            let undone = self.world.remove_body(id);
            self.edited(undone)?;
            return Err(e.into());
        }
        held.keep();
        self.reserved += added;
        Ok((id, added))
    }

    /// Adds an object, reserving its virtual particles in the daemon's budget; over the
    /// budget, it is removed again.
    fn add_object(&mut self, spec: ObjectSpec) -> Result<u64, ServiceError> {
        self.room_for_a_body()?;
        let before = self.world.virtual_particles();
        let r = self.world.add_object(spec);
        let id = self.edited(r)?;
        let points = (self.world.virtual_particles() - before) as u64;
        if let Err(e) = self.budget.reserve(points) {
            let undone = self.world.remove_object(id);
            self.edited(undone)?;
            return Err(e.into());
        }
        self.reserved += points;
        Ok(id)
    }

    /// Edits the bed inside a shape; a scene without a heightmap gets one of `cell` m cells,
    /// counted against `limits.max_terrain_cells` first.
    fn edit_terrain(&mut self, e: TerrainEditing) -> Result<(f64, u64), ServiceError> {
        let cell = if e.cell == 0.0 { self.world.scene().solver.spacing } else { e.cell };
        let limit = self.max_terrain_cells;
        if self.world.scene().terrain.map.is_none() && cell.is_finite() && cell > 0.0 {
            let (nx, ny) = crate::world::flat_map_size(self.world.scene(), cell);
            check_terrain_cells("cell", nx as u64, ny as u64, limit)?;
        }
        let r = self.world.edit_terrain(&e.shape, e.edit, e.amount, cell, limit);
        self.terrain_changed(r.map(|_| ()))
    }

    /// After a terrain edit: renderers get the new ground; replies with the time and the
    /// heightmap's cells.
    fn terrain_changed(&mut self, r: Result<(), WorldError>) -> Result<(f64, u64), ServiceError> {
        self.edited(r)?;
        self.shm.publish_terrain(&mut self.world);
        let cells = self.world.scene().terrain.map.as_ref().map_or(0, |m| (m.nx * m.ny) as u64);
        Ok((self.world.solver().time(), cells))
    }

    /// The outcome of stepping or of a read of the solver: a device failure pauses the scene.
    fn stepped<T>(&mut self, r: Result<T, StepError>) -> Result<T, ServiceError> {
        match r {
            Err(StepError::Device(e)) => Err(self.device_failed(e)),
            r => r.map_err(ServiceError::from),
        }
    }

    /// The outcome of an edit of the world: an edit reads the device's state first, and a
    /// read that failed pauses the scene like any other device failure.
    fn edited<T>(&mut self, r: Result<T, WorldError>) -> Result<T, ServiceError> {
        match r {
            Err(WorldError::Step(e)) => self.stepped(Err(e)),
            // A pose set on a GPU scene with dynamic objects reads the device back at once.
            Err(WorldError::Solver(SolverError::Device(e))) => Err(self.device_failed(e)),
            r => r.map_err(ServiceError::from),
        }
    }

    /// Why a `Step` begun at `started` for `caller` should stop before its next step, if it
    /// should: checked between steps, so a step in progress always completes.
    fn halt(&self, caller: &Reply<Stepped>, started: Instant) -> Option<Halt> {
        if self.stopping() || self.draining.load(std::sync::atomic::Ordering::Acquire) {
            Some(Halt::Stopping)
        } else if caller.is_closed() {
            Some(Halt::CallerGone)
        } else if started.elapsed() > self.max_step {
            Some(Halt::TooLong(self.max_step.as_secs_f64()))
        } else {
            None
        }
    }

    fn step_request(&mut self, amount: Amount, caller: &Reply<Stepped>) -> Result<Stepped, ServiceError> {
        if self.mode == Mode::RealTime {
            return Err(ServiceError::RealTimeStep);
        }
        let before = self.world.stats().steps;
        let started = Instant::now();
        // `Steps(n)`: n steps; `Seconds(s)`: to the requested target, in at most
        // MAX_STEP_STEPS steps (steps so small that a request would take unboundedly many are
        // refused; a step of no time is StepError::Stalled).
        let (until, most) = match amount {
            Amount::Steps(n) => (f64::INFINITY, n),
            Amount::Seconds(s) => {
                let until = self.requested.max(self.world.solver().time()) + s;
                self.requested = until;
                (until, MAX_STEP_STEPS)
            }
        };
        let reached = |w: &Self| w.world.solver().time() >= until - crate::solver::TIME_SLACK;
        let (mut taken, mut halted, mut result) = (0u64, None, Ok(()));
        while taken < most && !reached(self) {
            halted = self.halt(caller, started);
            if halted.is_some() {
                break;
            }
            result = self.step_once(until);
            if result.is_err() {
                break;
            }
            taken += 1;
        }
        // The last frame is out when the Step returns, read-back or not.
        let flushed = self.shm.flush();
        self.stepped(result.and(flushed.map_err(StepError::from)))?;
        let time = self.world.solver().time();
        let short = match (halted, amount) {
            (Some(why), _) => Some(ServiceError::StepStopped { why, time, steps: taken }),
            (None, Amount::Seconds(_)) if !reached(self) => Some(ServiceError::TooManySteps { time, steps: taken }),
            _ => None,
        };
        // A Step that stopped short leaves the state as far as it got; the next `Step
        // { seconds }` goes on from there, as after `Step { steps }`.
        if short.is_some() || matches!(amount, Amount::Steps(_)) {
            self.requested = time;
        }
        if let Some(e) = short {
            return Err(e);
        }
        let total = self.world.stats().steps;
        Ok(Stepped { time, steps: total - before, total_steps: total })
    }
}
