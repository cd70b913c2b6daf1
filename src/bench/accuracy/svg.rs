//! `pareto.svg`: the study's plot, drawn by hand as SVG text so that the benchmark needs no
//! plotting library: one log-log panel per case, error against wall seconds per simulated
//! second.

use std::fmt::Write as _;

use super::{Case, Measurement, Reference};
use crate::sph::{KernelChoice, LatticeKind, Smoothing};

/// `pareto.svg`: per case, headline error against wall seconds per simulated second, both
/// logarithmic; kernels by colour, lattices by shape, adaptive smoothing lengths hollow, the
/// Pareto front joined, reference runs as black squares.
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
        let label = case.headline_label();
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
            // Lattices by shape (a circle for square, a triangle for hex), smoothing lengths by
            // fill (solid fixed, hollow adaptive).
            let paint = match k.smoothing {
                Smoothing::Fixed => format!("fill=\"{colour}\" fill-opacity=\"0.6\""),
                Smoothing::Adaptive => format!("fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\""),
            };
            let (cx, cy) = (px(x), py(y));
            let shape = match k.lattice {
                LatticeKind::Square => format!("circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"{r:.1}\""),
                LatticeKind::Hex => format!(
                    "polygon points=\"{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}\"",
                    cx,
                    cy - 1.2 * r,
                    cx - 1.04 * r,
                    cy + 0.6 * r,
                    cx + 1.04 * r,
                    cy + 0.6 * r
                ),
            };
            let tag = shape.split(' ').next().expect("a tag");
            let _ = writeln!(
                s,
                "<{shape} {paint}><title>s={} H/s={} {} {} cfl={} {} {}</title></{tag}>",
                k.spacing,
                k.smoothing_ratio,
                k.kernel.name(),
                k.integrator.name(),
                k.cfl,
                k.lattice.name(),
                k.smoothing.name()
            );
        }
    }
    let _ = writeln!(
        s,
        "<text x=\"{margin}\" y=\"{}\">blue: consistent kernel, orange: paper's pair; circles: square lattice, triangles: hex; hollow: adaptive smoothing length; larger: coarser spacing; red line: the Pareto front; black squares: reference solver</text>\n</svg>",
        height - 10.0
    );
    s
}
