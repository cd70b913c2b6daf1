//! The demo scene `swpd` starts with (`demo` in the config): the preset, running in real time
//! and published to shared memory when the path is on, so that the first thing a newcomer's
//! viewer shows is water in motion.
//!
//! A preset's objects move in straight lines and would leave the domain within seconds, after
//! which the water settles into stillness for as long as the daemon runs. The demo therefore
//! steers each kinematic object round the domain's centre (the water moves the dynamic ones),
//! through the same `MoveObject` path a game server uses (as `clients/python/game_server.py`
//! does): a circle through where the preset placed it, at the speed the preset gave it.

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;
use std::time::Duration;

use glam::DVec2;

use super::error::ServiceError;
use super::registry::{Created, Registry, SceneRef};
use super::worker::{Command, Mode};
use crate::solver::{BackendChoice, ObjectMotion};

/// How often the demo sets its objects' poses, in wall time: between two updates an object
/// moves on along its tangent, which at this rate strays millimetres from the circle.
const STEER_EVERY: Duration = Duration::from_millis(33);

/// Speed of an object the preset gave none, m/s.
const DEFAULT_SPEED: f64 = 1.0;

/// Creates the `config.demo` preset (none if it is empty) and starts steering its objects.
pub async fn start(registry: &Arc<Registry>) -> Result<Option<Created>, ServiceError> {
    let name = registry.config().demo.clone();
    if name.is_empty() {
        return Ok(None);
    }
    // The config was checked: the preset exists and parses.
    let preset = crate::scene::preset(&name).ok_or_else(|| ServiceError::bad("demo", "no such preset"))?;
    let mut scene = preset.scene()?;
    scene.output.shared_memory = registry.config().shm.enabled;
    let created = registry.create(scene, name, BackendChoice::Auto, Mode::RealTime).await?;
    let scene = registry.get(&created.id)?;
    let info = scene.ask(Command::Info).await?;
    let (lo, hi): (DVec2, DVec2) = (info.scene.domain.min.into(), info.scene.domain.max.into());
    // The water moves the dynamic objects; the demo steers the kinematic ones.
    let dynamic = |k: usize| info.scene.object.get(k).is_some_and(|o| o.dynamic);
    let circles: Vec<(u64, Circle)> = info
        .objects
        .iter()
        .enumerate()
        .filter(|&(k, _)| !dynamic(k))
        .filter_map(|(_, (id, _, pose, _))| pose.map(|m| (*id, Circle::through(0.5 * (lo + hi), &m))))
        .collect();
    if !circles.is_empty() {
        tokio::spawn(steer(scene, circles));
    }
    Ok(Some(created))
}

/// Sets each object's pose on its circle at the scene's time, until the scene is gone.
async fn steer(scene: SceneRef, circles: Vec<(u64, Circle)>) {
    let mut tick = tokio::time::interval(STEER_EVERY);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tick.tick().await;
        // The time the worker last reported: a pose lands a step or so later, which its
        // velocity along the circle covers.
        let time = scene.summary().time;
        for (id, circle) in &circles {
            match scene.ask(|reply| Command::Move(*id, circle.at(time), reply)).await {
                // The scene is gone (deleted, or the daemon is stopping): so is its demo.
                Err(ServiceError::Deleted(_) | ServiceError::Stopped(_)) => return,
                // A full queue or an object a client removed: the next tick tries again.
                Err(e) => tracing::debug!(%e, object = id, "demo pose not applied"),
                Ok(_) => {}
            }
        }
    }
}

/// A circle an object runs round at constant speed, heading along it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre, m.
    pub centre: DVec2,
    /// Radius, m.
    pub radius: f64,
    /// Angle of the object's position from the centre at time 0, radians.
    pub phase: f64,
    /// Angular velocity, rad/s (negative: clockwise).
    pub rate: f64,
}

impl Circle {
    /// The circle round `centre` through `m`'s position, run at `m`'s speed (or
    /// [`DEFAULT_SPEED`]), in the sense `m`'s velocity turns about the centre
    /// (anticlockwise when it points straight at or away from it).
    pub fn through(centre: DVec2, m: &ObjectMotion) -> Circle {
        let offset = m.position - centre;
        let radius = offset.length().max(0.1);
        let speed = match m.velocity.length() {
            s if s > 0.0 => s,
            _ => DEFAULT_SPEED,
        };
        let sense = if offset.perp_dot(m.velocity) < 0.0 { -1.0 } else { 1.0 };
        Circle { centre, radius, phase: offset.y.atan2(offset.x), rate: sense * speed / radius }
    }

    /// The pose at simulated time `t`: on the circle, moving along it, heading along it.
    pub fn at(&self, t: f64) -> ObjectMotion {
        let a = self.phase + self.rate * t;
        let (s, c) = a.sin_cos();
        let heading = a + FRAC_PI_2 * self.rate.signum();
        ObjectMotion {
            position: self.centre + self.radius * DVec2::new(c, s),
            angle: heading,
            velocity: self.rate * self.radius * DVec2::new(-s, c),
            angular_velocity: self.rate,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_circle_passes_through_the_start_and_moves_along_itself() {
        let start = ObjectMotion {
            position: DVec2::new(0.8, 2.0),
            angle: 0.0,
            velocity: DVec2::new(0.0, -1.0),
            angular_velocity: 0.0,
        };
        let c = Circle::through(DVec2::new(2.0, 2.0), &start);
        assert!((c.radius - 1.2).abs() < 1e-12);
        let p0 = c.at(0.0);
        assert!((p0.position - start.position).length() < 1e-12, "starts where the object is");
        assert!((p0.velocity - start.velocity).length() < 1e-12, "in the sense it was going");
        for t in [0.3, 1.7, 40.0] {
            let p = c.at(t);
            assert!(((p.position - c.centre).length() - 1.2).abs() < 1e-9, "stays on the circle");
            assert!((p.velocity.length() - 1.0).abs() < 1e-9, "at the preset's speed");
            let dt = 1e-6;
            let ahead = (c.at(t + dt).position - p.position) / dt;
            assert!((ahead - p.velocity).length() < 1e-4, "the velocity is the motion's");
            let heading = DVec2::from_angle(p.angle);
            assert!(heading.perp_dot(p.velocity).abs() < 1e-9, "it heads where it goes");
        }
    }
}
