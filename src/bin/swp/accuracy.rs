//! `swp bench accuracy`: the matrix of knobs over the analytic cases, written as `runs.csv`,
//! `summary.md` (tables with the Pareto front marked) and `pareto.svg` (error against wall
//! time per simulated second, log-log, one panel per case). Files are written to a temporary
//! name and renamed, so a run that fails leaves no half-written output.

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::Path;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use swp::accuracy::{measure, pareto, Case, Knobs, Measurement};
use swp::scene::Integrator;
use swp::solver::Device;
use swp::sph::KernelChoice;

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
                                out.push((case, Knobs { spacing, smoothing_ratio, kernel, integrator, cfl }));
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

/// Runs the matrix with a progress bar on a terminal.
pub fn run(matrix: &Matrix, device: &Device) -> anyhow::Result<Vec<Measurement>> {
    let runs = matrix.runs();
    let bar = if std::io::stderr().is_terminal() {
        let bar = ProgressBar::with_draw_target(Some(runs.len() as u64), ProgressDrawTarget::stderr());
        bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} {msg} eta {eta}").expect("valid template"));
        bar
    } else {
        ProgressBar::hidden()
    };
    let mut out = Vec::with_capacity(runs.len());
    for (case, knobs) in runs {
        bar.set_message(format!(
            "{} s={} H/s={} {}",
            case.name(),
            knobs.spacing,
            knobs.smoothing_ratio,
            knobs.kernel.name()
        ));
        out.push(measure(case, knobs, device)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(out)
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.6e}"))
}

/// One run's `runs.csv` columns, name beside value, so the header and the rows cannot drift
/// apart.
fn columns(m: &Measurement, on_front: bool) -> Vec<(&'static str, String)> {
    let k = &m.knobs;
    vec![
        ("case", m.case.name().into()),
        ("backend", m.backend.into()),
        ("spacing", k.spacing.to_string()),
        ("smoothing_ratio", k.smoothing_ratio.to_string()),
        ("kernel", k.kernel.name().into()),
        ("integrator", k.integrator.name().into()),
        ("cfl", k.cfl.to_string()),
        ("particles", m.particles.to_string()),
        ("steps", m.steps.to_string()),
        ("sim_seconds", format!("{:.6}", m.sim_seconds)),
        ("wall_seconds", format!("{:.6}", m.wall_seconds)),
        ("wall_per_sim_second", format!("{:.6}", m.wall_per_sim_second)),
        ("dt_mean", format!("{:.6e}", m.dt_mean)),
        ("l1", opt(m.l1)),
        ("l2", opt(m.l2)),
        ("linf", opt(m.linf)),
        ("particle_l1", opt(m.particle_l1)),
        ("particle_l2", opt(m.particle_l2)),
        ("particle_linf", opt(m.particle_linf)),
        ("front_exact", opt(m.front_exact)),
        ("front_error", opt(m.front_error)),
        ("period_error", opt(m.period_error)),
        ("amplitude_kept", opt(m.amplitude_kept)),
        ("asymmetry", opt(m.asymmetry)),
        ("pareto", on_front.to_string()),
    ]
}

/// `runs.csv`: one row per run, the header naming every column; `front` as [`front_set`].
pub fn csv(rows: &[Measurement], front: &[usize]) -> String {
    let mut s = String::new();
    for (i, m) in rows.iter().enumerate() {
        let cols = columns(m, front.contains(&i));
        if i == 0 {
            s += &cols.iter().map(|c| c.0).collect::<Vec<_>>().join(",");
            s.push('\n');
        }
        s += &cols.into_iter().map(|c| c.1).collect::<Vec<_>>().join(",");
        s.push('\n');
    }
    s
}

/// Indices of the rows on their case's Pareto front of (wall per simulated second, headline
/// error): computed once, marked in every output.
pub fn front_set(rows: &[Measurement]) -> Vec<usize> {
    let mut on = Vec::new();
    for case in Case::ALL {
        let idx: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].case == case).collect();
        let pts: Vec<(f64, f64)> =
            idx.iter().map(|&i| (rows[i].wall_per_sim_second, case.headline(&rows[i]))).collect();
        on.extend(pareto(&pts).into_iter().map(|k| idx[k]));
    }
    on
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{:.2} %", 100.0 * x))
}

/// `summary.md`: a table per case, cheapest first, Pareto runs (`front`) in bold.
pub fn markdown(rows: &[Measurement], front: &[usize], command: &str) -> String {
    let mut s = format!("# swp bench accuracy\n\n`{command}`\n\nBold: the Pareto front of its case (no run is both cheaper and more accurate).\n");
    for case in Case::ALL {
        let mut idx: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].case == case).collect();
        if idx.is_empty() {
            continue;
        }
        idx.sort_by(|&a, &b| rows[a].wall_per_sim_second.total_cmp(&rows[b].wall_per_sim_second));
        let _ = writeln!(s, "\n## {}\n", case.name());
        s.push_str("| spacing | H/s | kernel | integrator | CFL | particles | steps | mean dt | wall s / sim s | L1 | L2 | L∞ | particle L1 | front error | period error | amplitude kept | asymmetry |\n");
        s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for i in idx {
            let (m, k) = (&rows[i], &rows[i].knobs);
            let b = if front.contains(&i) { "**" } else { "" };
            let _ = writeln!(
                s,
                "| {b}{}{b} | {} | {} | {} | {} | {} | {} | {:.2e} s | {b}{:.3}{b} | {b}{}{b} | {} | {} | {} | {} | {} | {} | {} |",
                k.spacing,
                k.smoothing_ratio,
                k.kernel.name(),
                k.integrator.name(),
                k.cfl,
                m.particles,
                m.steps,
                m.dt_mean,
                m.wall_per_sim_second,
                pct(m.l1),
                pct(m.l2),
                pct(m.linf),
                pct(m.particle_l1),
                m.front_error.map_or("–".into(), |e| format!("{e:.3} m")),
                pct(m.period_error),
                m.amplitude_kept.map_or("–".into(), |a| format!("{a:.3}")),
                pct(m.asymmetry),
            );
        }
    }
    s
}

/// Another solver's runs of the same cases (`scripts/anuga_dambreak.py` writes them): drawn
/// on the same panels as black squares.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// The case.
    pub case: Case,
    /// Which solver and resolution.
    pub label: String,
    /// Wall seconds per simulated second.
    pub cost: f64,
    /// Relative L1 height error.
    pub error: f64,
}

/// Reads a reference CSV with the columns `case`, `solver`, `dx`, `wall_per_sim_second`, `l1`.
pub fn read_reference(path: &Path) -> anyhow::Result<Vec<Reference>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().context("an empty reference file")?.split(',').collect();
    let col = |name: &str| {
        header.iter().position(|h| *h == name).with_context(|| format!("{}: no column {name}", path.display()))
    };
    let (case, solver, dx, cost, l1) =
        (col("case")?, col("solver")?, col("dx")?, col("wall_per_sim_second")?, col("l1")?);
    lines
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let bad = || format!("{} line {}: {line:?}", path.display(), i + 2);
            let number = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok()).with_context(bad);
            Ok(Reference {
                case: f.get(case).and_then(|c| Case::from_name(c)).with_context(bad)?,
                label: format!("{} dx={}", f.get(solver).with_context(bad)?, f.get(dx).with_context(bad)?),
                cost: number(cost)?,
                error: number(l1)?,
            })
        })
        .collect()
}

/// `pareto.svg`: per case, headline error against wall seconds per simulated second, both
/// logarithmic; kernels by colour, the Pareto front joined, reference runs as black squares.
pub fn svg(rows: &[Measurement], front: &[usize], refs: &[Reference]) -> String {
    let cases: Vec<Case> = Case::ALL.into_iter().filter(|c| rows.iter().any(|m| m.case == *c)).collect();
    let (pw, ph, margin) = (420.0, 300.0, 60.0);
    let width = margin + cases.len().max(1) as f64 * (pw + margin);
    let height = ph + 2.0 * margin + 30.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    for (c, case) in cases.iter().enumerate() {
        let pts: Vec<(usize, f64, f64)> = (0..rows.len())
            .filter(|&i| rows[i].case == *case)
            .map(|i| (i, rows[i].wall_per_sim_second, case.headline(&rows[i])))
            .filter(|p| p.1 > 0.0 && p.2 > 0.0 && p.1.is_finite() && p.2.is_finite())
            .collect();
        let others: Vec<&Reference> =
            refs.iter().filter(|r| r.case == *case && r.cost > 0.0 && r.error > 0.0).collect();
        let x0 = margin + c as f64 * (pw + margin);
        let y0 = margin;
        let _ =
            writeln!(s, "<rect x=\"{x0}\" y=\"{y0}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"#444\"/>");
        let label = if *case == Case::CircularDamBreak { "front radius error" } else { "relative L1 height error" };
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" font-weight=\"bold\">{}</text>",
            x0 + pw / 2.0,
            y0 - 10.0,
            case.name()
        );
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">wall s per simulated s</text>",
            x0 + pw / 2.0,
            y0 + ph + 40.0
        );
        let _ = writeln!(
            s,
            "<text transform=\"translate({},{}) rotate(-90)\" text-anchor=\"middle\">{label}</text>",
            x0 - 42.0,
            y0 + ph / 2.0
        );
        if pts.is_empty() {
            continue;
        }
        // Axes span whole decades around the data.
        let decades = |v: &mut dyn Iterator<Item = f64>| {
            let (lo, hi) = v.fold((f64::MAX, f64::MIN), |(lo, hi), x| (lo.min(x.log10()), hi.max(x.log10())));
            (lo.floor(), hi.ceil().max(lo.floor() + 1.0))
        };
        let (xl, xh) = decades(&mut pts.iter().map(|p| p.1).chain(others.iter().map(|r| r.cost)));
        let (yl, yh) = decades(&mut pts.iter().map(|p| p.2).chain(others.iter().map(|r| r.error)));
        let px = |v: f64| x0 + (v.log10() - xl) / (xh - xl) * pw;
        let py = |v: f64| y0 + ph - (v.log10() - yl) / (yh - yl) * ph;
        for d in xl as i32..=xh as i32 {
            let x = x0 + (d as f64 - xl) / (xh - xl) * pw;
            let _ = writeln!(s, "<line x1=\"{x}\" y1=\"{y0}\" x2=\"{x}\" y2=\"{}\" stroke=\"#ddd\"/><text x=\"{x}\" y=\"{}\" text-anchor=\"middle\">1e{d}</text>", y0 + ph, y0 + ph + 16.0);
        }
        for d in yl as i32..=yh as i32 {
            let y = y0 + ph - (d as f64 - yl) / (yh - yl) * ph;
            let _ = writeln!(s, "<line x1=\"{x0}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{}\" text-anchor=\"end\">1e{d}</text>", x0 + pw, x0 - 4.0, y + 4.0);
        }
        let mut on: Vec<&(usize, f64, f64)> = pts.iter().filter(|p| front.contains(&p.0)).collect();
        on.sort_by(|a, b| a.1.total_cmp(&b.1));
        let path: Vec<String> = on.iter().map(|p| format!("{:.1},{:.1}", px(p.1), py(p.2))).collect();
        let _ = writeln!(
            s,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"1.5\"/>",
            path.join(" ")
        );
        for r in &others {
            let _ = writeln!(
                s,
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"9\" height=\"9\" fill=\"black\"><title>{}</title></rect>",
                px(r.cost) - 4.5,
                py(r.error) - 4.5,
                r.label
            );
        }
        for &(i, x, y) in &pts {
            let k = &rows[i].knobs;
            let colour = if k.kernel == KernelChoice::Paper { "#ff7f0e" } else { "#1f77b4" };
            let r = 2.0 + 8.0 * k.spacing.min(0.05) / 0.05;
            let _ = writeln!(
                s,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{r:.1}\" fill=\"{colour}\" fill-opacity=\"0.6\"><title>s={} H/s={} {} {} cfl={}</title></circle>",
                px(x),
                py(y),
                k.spacing,
                k.smoothing_ratio,
                k.kernel.name(),
                k.integrator.name(),
                k.cfl
            );
        }
    }
    let _ = writeln!(
        s,
        "<text x=\"{margin}\" y=\"{}\">blue: consistent kernel, orange: paper's pair; larger dots: coarser spacing; red line: the Pareto front; black squares: reference solver</text>\n</svg>",
        height - 10.0
    );
    s
}

/// Writes `name` in `dir` all or nothing.
pub fn write(dir: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    let tmp = dir.join(format!(".{name}.tmp"));
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, dir.join(name)).with_context(|| format!("writing {}", dir.join(name).display()))?;
    Ok(())
}
