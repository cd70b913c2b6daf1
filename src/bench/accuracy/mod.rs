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
use crate::scene::{Integrator, SolverSettings};
use crate::solver::{BackendChoice, Device};
use crate::sph::{KernelChoice, LatticeKind, Smoothing};
use crate::terrain::BedSlope;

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
    /// Fixed or adaptive smoothing lengths.
    pub smoothings: Vec<Smoothing>,
    /// Caps of the adaptive smoothing length (they change nothing with a fixed one).
    pub growths: Vec<f64>,
    /// Ways of reading the bed's slope (they change nothing on a flat bed).
    pub bed_slopes: Vec<BedSlope>,
}

impl Matrix {
    /// Every combination of knobs, per case, the knobs listed first varying slowest.
    fn runs(&self) -> Vec<(Case, Knobs)> {
        /// Every knob set of `sets` with each of `values` in turn.
        fn vary<T: Copy>(sets: Vec<Knobs>, values: &[T], set: impl Fn(&mut Knobs, T)) -> Vec<Knobs> {
            let mut out = Vec::with_capacity(sets.len() * values.len());
            for k in sets {
                for &v in values {
                    let mut k = k;
                    set(&mut k, v);
                    out.push(k);
                }
            }
            out
        }
        let knobs = vec![Knobs::of(&SolverSettings::default())];
        let knobs = vary(knobs, &self.spacings, |k, v| k.spacing = v);
        let knobs = vary(knobs, &self.ratios, |k, v| k.smoothing_ratio = v);
        let knobs = vary(knobs, &self.kernels, |k, v| k.kernel = v);
        let knobs = vary(knobs, &self.integrators, |k, v| k.integrator = v);
        let knobs = vary(knobs, &self.cfls, |k, v| k.cfl = v);
        let knobs = vary(knobs, &self.lattices, |k, v| k.lattice = v);
        let knobs = vary(knobs, &self.smoothings, |k, v| k.smoothing = v);
        // The cap means nothing to a fixed smoothing length: its runs would repeat.
        let mut knobs = vary(knobs, &self.growths, |k, v| {
            if k.smoothing == Smoothing::Adaptive {
                k.max_smoothing_growth = v
            }
        });
        knobs.dedup();
        let knobs = vary(knobs, &self.bed_slopes, |k, v| k.bed_slope = v);
        // A flat case runs each set of the other knobs once, with the default bed slope (the
        // slope varies fastest, so its repeats are neighbours).
        let mut flat: Vec<Knobs> = knobs.iter().map(|&k| Knobs { bed_slope: BedSlope::default(), ..k }).collect();
        flat.dedup();
        self.cases
            .iter()
            .flat_map(|&case| if case.has_terrain() { &knobs } else { &flat }.iter().map(move |&k| (case, k)))
            .collect()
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
            lattices: vec![SolverSettings::default().lattice],
            smoothings: vec![SolverSettings::default().smoothing],
            growths: vec![SolverSettings::default().max_smoothing_growth],
            bed_slopes: vec![BedSlope::default()],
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
        input::all_positive("--cfls", &m.cfls)?;
        input::all_positive("--max-smoothing-growths", &m.growths)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `cases` at spacings 0.04 and 0.02 m, one setting of every other knob.
    fn two_spacings(cases: Vec<Case>) -> Matrix {
        Matrix {
            cases,
            spacings: vec![0.04, 0.02],
            ratios: vec![4.0],
            kernels: vec![KernelChoice::Consistent],
            integrators: vec![Integrator::SymplecticEuler],
            cfls: vec![0.5],
            lattices: vec![LatticeKind::Square],
            smoothings: vec![Smoothing::Fixed],
            growths: vec![2.0],
            bed_slopes: vec![BedSlope::Point],
        }
    }

    /// Every combination, the first-listed knobs varying slowest, and the cap on `H / H₀` only
    /// for adaptive runs (a fixed run would repeat once per cap).
    #[test]
    fn the_matrix_runs_every_combination_once() {
        let m = Matrix {
            smoothings: vec![Smoothing::Fixed, Smoothing::Adaptive],
            growths: vec![2.0, 3.0],
            ..two_spacings(vec![Case::Ritter, Case::StandingWave])
        };
        let runs = m.runs();
        let row = |(c, k): &(Case, Knobs)| (*c, k.spacing, k.smoothing, k.max_smoothing_growth);
        let fixed = SolverSettings::default().max_smoothing_growth;
        let want: Vec<_> = [Case::Ritter, Case::StandingWave]
            .into_iter()
            .flat_map(|c| {
                [0.04, 0.02].into_iter().flat_map(move |s| {
                    [(Smoothing::Fixed, fixed), (Smoothing::Adaptive, 2.0), (Smoothing::Adaptive, 3.0)]
                        .map(|(sm, g)| (c, s, sm, g))
                })
            })
            .collect();
        assert_eq!(runs.iter().map(row).collect::<Vec<_>>(), want);
    }

    /// The bed slope varies for the terrain cases only: a flat case runs each other set of
    /// knobs once, whichever bed slopes are asked for.
    #[test]
    fn the_bed_slope_varies_over_terrain_only() {
        for slopes in [vec![BedSlope::Point, BedSlope::Kernel], vec![BedSlope::Kernel]] {
            let m = Matrix { bed_slopes: slopes.clone(), ..two_spacings(vec![Case::Ritter, Case::Thacker]) };
            let runs: Vec<_> = m.runs().iter().map(|(c, k)| (*c, k.spacing, k.bed_slope)).collect();
            let mut want: Vec<_> = [0.04, 0.02].map(|s| (Case::Ritter, s, BedSlope::default())).to_vec();
            want.extend([0.04, 0.02].into_iter().flat_map(|s| slopes.iter().map(move |&b| (Case::Thacker, s, b))));
            assert_eq!(runs, want, "bed slopes {slopes:?}");
        }
    }
}
