//! The human-readable table of run summaries that `afc run` and `afc compare` print.

use afc::metrics::Summary;
use std::fmt::Write;

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:.2}"))
}

/// A table of one or more summaries of the same scenario, side by side.
pub fn table(description: &str, runs: &[&Summary], notes: &[String]) -> String {
    let mut s = String::new();
    let first = runs[0];
    let _ = writeln!(s, "{} — {} ({}, {})", first.scenario, description, first.system, first.family);
    for n in notes {
        let _ = writeln!(s, "  {n}");
    }
    let _ = writeln!(s, "  patterns: {}", first.patterns.join(", "));
    let _ = write!(s, "\n{:<34}", "");
    for r in runs {
        let _ = write!(s, "{:>16}", r.allocation);
    }
    s.push('\n');
    let mut row = |label: &str, f: &dyn Fn(&Summary) -> String| {
        let _ = write!(s, "{label:<34}");
        for r in runs {
            let _ = write!(s, "{:>16}", f(r));
        }
        s.push('\n');
    };
    row("tracking rms", &|r| format!("{:.4e}", r.tracking.rms));
    row("tracking peak", &|r| format!("{:.4e}", r.tracking.peak));
    row("tracking final", &|r| format!("{:.4e}", r.tracking.last));
    row("saturated steps (plant clipped)", &|r| {
        format!("{:.2} %", 100.0 * r.saturation_fraction)
    });
    row("steps with an actuator at a limit", &|r| {
        format!("{:.2} %", 100.0 * r.limit_fraction)
    });
    row("force lost to clipping (rms)", &|r| format!("{:.3e}", r.force_error_rms));
    row("allocation latency median [ns]", &|r| r.allocation_latency_ns.median.to_string());
    row("allocation latency p99 [ns]", &|r| r.allocation_latency_ns.p99.to_string());
    row("allocation latency max [ns]", &|r| r.allocation_latency_ns.max.to_string());
    row("control step latency median [ns]", &|r| r.step_latency_ns.median.to_string());
    row("control step latency p99 [ns]", &|r| r.step_latency_ns.p99.to_string());
    row("QP solves / Clarabel / fallbacks", &|r| {
        format!("{}/{}/{}", r.qp_solves, r.clarabel_solves, r.solver_fallbacks)
    });
    row("estimates inside their boxes", &|r| {
        if r.estimates_inside_boxes {
            "yes".into()
        } else {
            "NO".into()
        }
    });
    row("wall time [s]", &|r| format!("{:.2}", r.wall_time_s));
    let nseg = first.segments.len();
    for k in 0..nseg {
        let seg = &first.segments[k];
        let _ = writeln!(s, "segment {}–{} s", seg.start_s, seg.end_s);
        let mut row = |label: &str, f: &dyn Fn(&afc::metrics::Segment) -> String| {
            let _ = write!(s, "  {label:<32}");
            for r in runs {
                let _ = write!(s, "{:>16}", r.segments.get(k).map_or_else(|| "—".to_string(), f));
            }
            s.push('\n');
        };
        row("rms", &|g| format!("{:.4e}", g.rms));
        row("peak", &|g| format!("{:.4e}", g.peak));
        row("final", &|g| format!("{:.4e}", g.last));
        row("final / peak", &|g| format!("{:.2} %", 100.0 * g.last / g.peak.max(1e-300)));
        row("peak over last 10 % / peak", &|g| {
            format!("{:.2} %", 100.0 * g.tail_peak / g.peak.max(1e-300))
        });
        row("settling time [s]", &|g| opt(g.settling_time_s));
        row("saturated steps", &|g| format!("{:.2} %", 100.0 * g.saturation_fraction));
    }
    let files: Vec<String> = runs
        .iter()
        .flat_map(|r| [&r.outputs.mcap, &r.outputs.svg, &r.outputs.csv])
        .flatten()
        .cloned()
        .collect();
    if !files.is_empty() {
        let _ = writeln!(s, "\nwritten: {}", files.join(", "));
    }
    s
}
