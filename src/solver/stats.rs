//! Step statistics: which passes ran, how often, and how long they took.

use std::time::Duration;

use serde::Serialize;

/// Every pass a step can be assembled from, in pipeline order. A scene's step runs only the
/// passes its effects call for (see [`super::Effects::plan`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Pass {
    /// Velocity and position update with boundary conditions (symplectic Euler: full kick and
    /// drift; leapfrog: half kick and drift).
    Integrate,
    /// Kinematic objects advance their pose and place their virtual particles.
    ObjectMove,
    /// Counting sort, phase 1: particles per cell.
    GridCount,
    /// Counting sort, phase 2: exclusive prefix sum.
    GridScan,
    /// Counting sort, phase 3: scatter into cell order and reorder particle state.
    GridScatter,
    /// Height by eq. (13) from the neighbouring water particles.
    Height,
    /// Height contribution of the mirror images behind walls.
    WallHeight,
    /// Pressure acceleration, eq. (20), with the artificial viscosity where enabled.
    Pressure,
    /// Pressure from the mirror images behind walls.
    WallPressure,
    /// Viscous acceleration, eq. (24).
    Viscosity,
    /// Counting sort of the objects' virtual particles.
    ObjectGrid,
    /// Pressure from the virtual particles of objects (sect. 4.5).
    ObjectForce,
    /// The bed's slope, `−g ∇b` at each particle: the source term of the shallow water
    /// equations over terrain.
    Terrain,
    /// Leapfrog's closing half kick.
    Kick,
    /// Reduction of the signal speed and acceleration for the next time step.
    TimeStep,
    /// Height-field raster (on request, not part of the step).
    Raster,
}

impl Pass {
    /// Every pass, in pipeline order.
    pub const ALL: [Pass; 16] = [
        Pass::Integrate,
        Pass::ObjectMove,
        Pass::GridCount,
        Pass::GridScan,
        Pass::GridScatter,
        Pass::Height,
        Pass::WallHeight,
        Pass::Pressure,
        Pass::WallPressure,
        Pass::Viscosity,
        Pass::ObjectGrid,
        Pass::ObjectForce,
        Pass::Terrain,
        Pass::Kick,
        Pass::TimeStep,
        Pass::Raster,
    ];

    /// The name in statistics and `meta.json`.
    pub fn name(self) -> &'static str {
        match self {
            Pass::Integrate => "integrate",
            Pass::ObjectMove => "object-move",
            Pass::GridCount => "grid-count",
            Pass::GridScan => "grid-scan",
            Pass::GridScatter => "grid-scatter",
            Pass::Height => "height",
            Pass::WallHeight => "wall-height",
            Pass::Pressure => "pressure",
            Pass::WallPressure => "wall-pressure",
            Pass::Viscosity => "viscosity",
            Pass::ObjectGrid => "object-grid",
            Pass::ObjectForce => "object-force",
            Pass::Terrain => "terrain",
            Pass::Kick => "kick",
            Pass::TimeStep => "time-step",
            Pass::Raster => "raster",
        }
    }

    fn index(self) -> usize {
        Pass::ALL.iter().position(|&p| p == self).expect("listed")
    }
}

/// How often one pass ran and the wall time it took in all.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PassStat {
    /// Pass name.
    pub name: &'static str,
    /// Times it ran.
    pub runs: u64,
    /// Total wall time, seconds.
    pub seconds: f64,
    /// GPU compute dispatches it recorded (0 on the CPU).
    pub dispatches: u64,
    /// GPU commands it recorded: dispatches, buffer copies and clears (0 on the CPU).
    pub commands: u64,
}

/// Counters of a solver since it was created.
#[derive(Debug, Clone, Default)]
pub struct StepStats {
    runs: [u64; Pass::ALL.len()],
    time: [Duration; Pass::ALL.len()],
    dispatches: [u64; Pass::ALL.len()],
    commands: [u64; Pass::ALL.len()],
    /// Steps taken.
    pub steps: u64,
    /// Smallest and largest step taken, seconds (0 before the first step).
    pub dt_min: f64,
    /// Largest step taken, seconds.
    pub dt_max: f64,
    /// GPU backend: compute passes the steps recorded (one a step, unless timestamps split it
    /// into one per pass that dispatches; 0 on the CPU).
    pub compute_passes: u64,
    /// GPU backend: wall time of the submitted step batches, seconds (per-pass times come from
    /// GPU timestamps where the adapter has them). 0 on the CPU.
    pub batch_seconds: f64,
}

impl StepStats {
    /// Counters that continue a run saved after `steps` steps of `dt_min` to `dt_max` s: what
    /// a restored snapshot starts from (the passes' counts and times start again).
    pub fn resumed(steps: u64, dt_min: f64, dt_max: f64) -> StepStats {
        StepStats { steps, dt_min, dt_max, ..StepStats::default() }
    }

    /// Records one run of `pass` that took `elapsed`.
    pub fn record(&mut self, pass: Pass, elapsed: Duration) {
        let i = pass.index();
        self.runs[i] += 1;
        self.time[i] += elapsed;
    }

    /// Records the GPU commands one run of `pass` recorded: `dispatches` compute dispatches
    /// among `commands` in all.
    pub fn record_commands(&mut self, pass: Pass, dispatches: u64, commands: u64) {
        let i = pass.index();
        self.dispatches[i] += dispatches;
        self.commands[i] += commands;
    }

    /// GPU compute dispatches `pass` recorded so far.
    pub fn dispatches(&self, pass: Pass) -> u64 {
        self.dispatches[pass.index()]
    }

    /// GPU commands (dispatches, copies, clears) `pass` recorded so far.
    pub fn commands(&self, pass: Pass) -> u64 {
        self.commands[pass.index()]
    }

    /// Records a completed step of `dt` seconds.
    pub fn record_step(&mut self, dt: f64) {
        self.dt_min = if self.steps == 0 { dt } else { self.dt_min.min(dt) };
        self.dt_max = self.dt_max.max(dt);
        self.steps += 1;
    }

    /// Adds the counters of `other` (a solver this one replaced) to these.
    pub fn absorb(&mut self, other: &StepStats) {
        for i in 0..Pass::ALL.len() {
            self.runs[i] += other.runs[i];
            self.time[i] += other.time[i];
            self.dispatches[i] += other.dispatches[i];
            self.commands[i] += other.commands[i];
        }
        if other.steps > 0 {
            self.dt_min = if self.steps == 0 { other.dt_min } else { self.dt_min.min(other.dt_min) };
            self.dt_max = self.dt_max.max(other.dt_max);
        }
        self.steps += other.steps;
        self.compute_passes += other.compute_passes;
        self.batch_seconds += other.batch_seconds;
    }

    /// How many times `pass` ran.
    pub fn runs(&self, pass: Pass) -> u64 {
        self.runs[pass.index()]
    }

    /// Every pass that ran at least once, in pipeline order.
    pub fn passes(&self) -> Vec<PassStat> {
        Pass::ALL
            .iter()
            .filter(|p| self.runs(**p) > 0)
            .map(|&p| PassStat {
                name: p.name(),
                runs: self.runs(p),
                seconds: self.time[p.index()].as_secs_f64(),
                dispatches: self.dispatches(p),
                commands: self.commands(p),
            })
            .collect()
    }
}
