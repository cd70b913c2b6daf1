//! `swp bench accuracy`: the matrix of knobs over the analytic cases (see [`Case`]), written as
//! `runs.csv`, `summary.md` (tables with the Pareto front marked) and `pareto.svg` (error
//! against wall time per simulated second, log-log, one panel per case). Files are written to a
//! temporary name and renamed, so a run that fails leaves no half-written output; arguments and
//! the reference file are checked before the output folder is made, so bad input writes nothing.

mod case;
mod reference;
mod report;
mod svg;

use std::fmt;
use std::path::PathBuf;

use serde::Serialize;

pub use case::{measure, norms, AccuracyError, Case, Knobs, Measurement};
pub use reference::{read_reference, Reference, ReferenceError};
pub use report::{csv, front_set, markdown, pareto, write};
pub use svg::svg;

use super::BenchError;
use crate::input::{self, ArgError};
use crate::scene::Integrator;
use crate::solver::{BackendChoice, Device};
use crate::sph::{KernelChoice, LatticeKind};

/// The matrix to run.
#[derive(Debug, Clone)]
pub struct Matrix {
    /// Cases.
    pub cases: Vec<Case>,
    /// Particle spacings, m.
    pub spacings: Vec<f64>,
    /// Smoothing ratios H / spacing.
    pub ratios: Vec<f64>,
    /// Kernel sets.
    pub kernels: Vec<KernelChoice>,
    /// Integrators.
    pub integrators: Vec<Integrator>,
    /// CFL numbers.
    pub cfls: Vec<f64>,
    /// Seeding lattices.
    pub lattices: Vec<LatticeKind>,
}

impl Matrix {
    /// Every combination of knobs, per case.
    fn runs(&self) -> Vec<(Case, Knobs)> {
        let mut out = Vec::new();
        for &case in &self.cases {
            for &spacing in &self.spacings {
                for &smoothing_ratio in &self.ratios {
                    for &kernel in &self.kernels {
                        for &integrator in &self.integrators {
                            for &cfl in &self.cfls {
                                for &lattice in &self.lattices {
                                    out.push((
                                        case,
                                        Knobs { spacing, smoothing_ratio, kernel, integrator, cfl, lattice },
                                    ));
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }

    /// The small matrix of `--smoke`, for CI: the cases asked for at two spacings, one setting
    /// of every other knob.
    pub fn smoke(self) -> Matrix {
        Matrix {
            spacings: vec![0.04, 0.02],
            ratios: vec![2.0],
            kernels: vec![KernelChoice::Consistent],
            integrators: vec![Integrator::SymplecticEuler],
            cfls: vec![0.25],
            lattices: vec![crate::scene::SolverSettings::default().lattice],
            ..self
        }
    }
}

/// What to run and where to write it.
#[derive(Debug, Clone)]
pub struct AccuracyArgs {
    /// Output folder (created; the three files are replaced whole).
    pub out: PathBuf,
    /// The matrix (replaced by [`Matrix::smoke`]'s with `smoke`).
    pub matrix: Matrix,
    /// Run the small matrix for CI instead.
    pub smoke: bool,
    /// Another solver's runs to draw on the plot.
    pub reference: Option<PathBuf>,
    /// Backend.
    pub backend: BackendChoice,
    /// The command line, quoted at the top of `summary.md` so that the study can be rerun.
    pub command: String,
}

impl AccuracyArgs {
    /// The matrix that runs: `--smoke`'s where asked for.
    pub fn matrix(&self) -> Matrix {
        if self.smoke {
            self.matrix.clone().smoke()
        } else {
            self.matrix.clone()
        }
    }

    /// Refuses spacings, ratios and CFL numbers that are not positive.
    pub fn check(&self) -> Result<(), ArgError> {
        let m = self.matrix();
        input::all_positive("--spacings", &m.spacings)?;
        input::all_positive("--ratios", &m.ratios)?;
        input::all_positive("--cfls", &m.cfls)
    }
}

/// The runs made, and where their files went.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyReport {
    /// Every run, in the matrix's order.
    pub runs: Vec<Measurement>,
    /// The output folder.
    pub out: PathBuf,
}

/// Where the files went.
impl fmt::Display for AccuracyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} runs: {}/runs.csv, summary.md, pareto.svg", self.runs.len(), self.out.display())
    }
}

/// Checks `args`, reads the reference runs, runs the matrix and writes the three files.
/// `progress` hears (runs done, runs in all, the next run's case and knobs) before each run.
pub fn run(
    args: &AccuracyArgs,
    progress: &mut dyn FnMut(usize, usize, Case, &Knobs),
) -> Result<AccuracyReport, BenchError> {
    args.check()?;
    let refs = match &args.reference {
        Some(path) => read_reference(path)?,
        None => Vec::new(),
    };
    let out = &args.out;
    std::fs::create_dir_all(out).map_err(BenchError::io("creating", out))?;
    let device = Device::choose(args.backend)?;
    let runs = args.matrix().runs();
    let mut rows = Vec::with_capacity(runs.len());
    for (done, &(case, knobs)) in runs.iter().enumerate() {
        progress(done, runs.len(), case, &knobs);
        rows.push(measure(case, knobs, &device)?);
    }
    let front = front_set(&rows);
    write(out, "runs.csv", &csv(&rows, &front))?;
    write(out, "summary.md", &markdown(&rows, &front, &args.command))?;
    write(out, "pareto.svg", &svg(&rows, &front, &refs))?;
    Ok(AccuracyReport { runs: rows, out: out.clone() })
}
