//! The study's outputs as text: `runs.csv` (one row per run), `summary.md` (a table per
//! case, the Pareto front in bold), and the Pareto front they and the plot mark, computed
//! once so that the three outputs cannot disagree about it.

use std::fmt::Write as _;
use std::path::Path;

use super::{Case, Knobs, Measurement};
use crate::bench::BenchError;
use crate::sph::Smoothing;

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.6e}"))
}

/// `fixed`, or `adaptive ×g` with the cap `g` on `H / H₀`.
fn smoothing_label(k: &Knobs) -> String {
    match k.smoothing {
        Smoothing::Fixed => "fixed".into(),
        Smoothing::Adaptive => format!("adaptive ×{}", k.max_smoothing_growth),
    }
}

/// One run's `runs.csv` columns, name beside value, so the header and the rows cannot drift
/// apart.
fn columns(m: &Measurement, on_front: bool) -> Vec<(&'static str, String)> {
    let k = &m.knobs;
    vec![
        ("case", m.case.name().into()),
        ("backend", m.backend.into()),
        ("adapter_type", m.adapter_type.into()),
        ("spacing", k.spacing.to_string()),
        ("smoothing_ratio", k.smoothing_ratio.to_string()),
        ("kernel", k.kernel.name().into()),
        ("integrator", k.integrator.name().into()),
        ("cfl", k.cfl.to_string()),
        ("lattice", k.lattice.name().into()),
        ("smoothing", k.smoothing.name().into()),
        ("max_smoothing_growth", k.max_smoothing_growth.to_string()),
        ("bed_slope", k.bed_slope.name().into()),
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
        ("profile_asymmetry", opt(m.profile_asymmetry)),
        ("angular_spread", opt(m.angular_spread)),
        ("speed_rms", opt(m.speed_rms)),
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
    let mut s = format!("# swp bench accuracy\n\n`{command}`\n\n");
    let mut devices: Vec<String> =
        rows.iter().map(|m| format!("{} on {} ({})", m.backend, m.adapter, m.adapter_type)).collect();
    devices.sort();
    devices.dedup();
    let _ = writeln!(s, "Run on {}.\n", devices.join("; "));
    s.push_str("Bold: the Pareto front of its case (no run is both cheaper and more accurate).\n");
    for case in Case::ALL {
        let mut idx: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].case == case).collect();
        if idx.is_empty() {
            continue;
        }
        idx.sort_by(|&a, &b| rows[a].wall_per_sim_second.total_cmp(&rows[b].wall_per_sim_second));
        let _ = writeln!(s, "\n## {}\n\nRanked by the {}.\n", case.name(), case.headline_label());
        s.push_str("| spacing | H/s | kernel | integrator | CFL | lattice | smoothing | bed slope | particles | steps | mean dt | wall s / sim s | L1 | L2 | L∞ | particle L1 | front error | period error | amplitude kept | asymmetry | profile asymmetry | angular spread | rms speed |\n");
        s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for i in idx {
            let (m, k) = (&rows[i], &rows[i].knobs);
            let b = if front.contains(&i) { "**" } else { "" };
            let _ = writeln!(
                s,
                "| {b}{}{b} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2e} s | {b}{:.3}{b} | {b}{}{b} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                k.spacing,
                k.smoothing_ratio,
                k.kernel.name(),
                k.integrator.name(),
                k.cfl,
                k.lattice.name(),
                smoothing_label(k),
                if m.case.has_terrain() { k.bed_slope.name() } else { "–" },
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
                pct(m.profile_asymmetry),
                pct(m.angular_spread),
                m.speed_rms.map_or("–".into(), |v| format!("{v:.1e} m/s")),
            );
        }
    }
    s
}

/// Indices of the runs on the Pareto front of (cost, error): no other run is both cheaper and
/// more accurate. Runs without a finite error are never on it.
pub fn pareto(points: &[(f64, f64)]) -> Vec<usize> {
    let ok = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    (0..points.len())
        .filter(|&i| {
            ok(&points[i])
                && !points.iter().any(|q| {
                    ok(q) && q.0 <= points[i].0 && q.1 <= points[i].1 && (q.0 < points[i].0 || q.1 < points[i].1)
                })
        })
        .collect()
}

/// Writes `name` in `dir` all or nothing.
pub fn write(dir: &Path, name: &str, text: &str) -> Result<(), BenchError> {
    let (tmp, to) = (dir.join(format!(".{name}.tmp")), dir.join(name));
    std::fs::write(&tmp, text).map_err(BenchError::io("writing", &tmp))?;
    std::fs::rename(&tmp, &to).map_err(BenchError::io("writing", &to))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pareto_front_keeps_only_undominated_runs() {
        let pts = [(1.0, 0.5), (2.0, 0.2), (3.0, 0.3), (4.0, 0.1), (1.5, f64::NAN), (1.0, 0.6)];
        assert_eq!(pareto(&pts), vec![0, 1, 3]);
    }
}
