//! How a worker answers each [`Command`]: the edits and queries of its world, the budget
//! accounting that goes with spawning and removing water, and `Step`.

use std::sync::Arc;
use std::time::Instant;

use super::{Command, Controlled, Mode, Reply, Stepped, Worker};
use crate::field::next_due;
use crate::service::error::{Halt, ServiceError};
use crate::service::frames::{Slot, Subscription};
use crate::service::request::{Amount, MAX_STEP_STEPS};
use crate::solver::StepError;
use crate::world::WorldError;

impl Worker {
    pub(super) fn handle(&mut self, command: Command) {
        match command {
            Command::Spawn(body, reply) => {
                let _ = reply.send(self.spawn(body));
            }
            Command::RemoveBody(id, reply) => {
                let r = self.world.remove_body(id);
                let r = self.edited(r).map(|n| {
                    let n = (n as u64).min(self.reserved);
                    self.budget.release(n);
                    self.reserved -= n;
                    n
                });
                let _ = reply.send(r);
            }
            Command::AddObject(spec, reply) => {
                let r = self.world.add_object(spec);
                let _ = reply.send(self.edited(r));
            }
            Command::RemoveObject(id, reply) => {
                let r = self.world.remove_object(id);
                let _ = reply.send(self.edited(r));
            }
            Command::Move(id, motion, reply) => {
                let r = self.world.move_object(id, motion).map(|()| self.world.solver().time());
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
            Command::Sample(points, reply) => {
                let time = self.world.solver().time();
                let r = self.world.solver_mut().sample(&points);
                let _ = reply.send(self.stepped(r).map(|s| (time, s)));
            }
            Command::Info(reply) => {
                let _ = reply.send(Ok(self.info()));
            }
            Command::Stats(reply) => {
                let r = self.stats().map_err(|e| self.device_failed(e));
                let _ = reply.send(r);
            }
            Command::EnableShm(spec, rate, reply) => {
                let _ = reply.send(self.enable_shm(spec, rate));
            }
            Command::DisableShm(reply) => {
                let r = self.shm.close().map_err(|e| self.device_failed(e));
                let _ = reply.send(r);
            }
            Command::Shutdown => unreachable!("handled by the loop"),
        }
    }

    /// Spawns a body, reserving its particles in the daemon's budget; over the budget, the
    /// spawn is undone exactly.
    fn spawn(&mut self, body: crate::scene::WaterBody) -> Result<(u64, u64), ServiceError> {
        // Particles that left through open boundaries give their budget back first. What the
        // device holds must be read for that: a failed read leaves the reservation as it is.
        let live = self.world.solver().diagnostics().map_err(|e| self.device_failed(e))?.particles as u64;
        if live < self.reserved {
            self.budget.release(self.reserved - live);
            self.reserved = live;
        }
        let r = self.world.spawn_body(body);
        let (id, added) = self.edited(r)?;
        let added = added as u64;
        if let Err(e) = self.budget.reserve(added) {
            let undone = self.world.remove_body(id);
            self.edited(undone)?;
            return Err(e.into());
        }
        self.reserved += added;
        Ok((id, added))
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
            r => r.map_err(ServiceError::from),
        }
    }

    /// Why a `Step` begun at `started` for `caller` should stop before its next step, if it
    /// should: checked between steps, so a step in progress always completes.
    fn halt(&self, caller: &Reply<Stepped>, started: Instant) -> Option<Halt> {
        if self.stopping() {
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
        let reached = |w: &Self| w.world.solver().time() >= until - 5e-10;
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
