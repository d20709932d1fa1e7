//! Limit sweeps: `afc sweep SCENARIO --limit-scale FROM:TO:STEPS`.
//!
//! The scenario (its own failures, no draws) runs with fixed and with QP allocation, every
//! actuator limit (lower, upper, rate) multiplied by each of STEPS evenly spaced factors from
//! FROM to TO. Per allocation and factor: the tracking RMS and peak, whether every segment
//! settles (as in a campaign, see [`super`]); per allocation the *breakdown*: the smallest
//! factor from which on (up to TO) every run settles (`settles_down_to`), and the smallest
//! factor at which a run settles at all. Written as `limits.csv`, `limits.json` and the figure
//! `limits.svg` (RMS and peak error against the factor, one line per allocation, filled
//! markers where every segment settles, a vertical line at each allocation's breakdown).

use super::draw::{scaled_text, Drawn};
use super::{run_metrics, CampaignError, Row};
use crate::control::AllocationMode;
use crate::plants::PhysicalUnits;
use crate::progress::Progress;
use crate::record::svg::{norm_unit, with_unit, Axis, Chart, Line, Panel, Rule, Scale, Shade, PALETTE};
use crate::record::write_atomic;
use crate::scenario::{self, Overrides, Scenario, SolverChoice};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use std::str::FromStr;

/// STEPS evenly spaced factors from FROM to TO.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleGrid {
    pub from: f64,
    pub to: f64,
    pub steps: usize,
}

impl ScaleGrid {
    pub fn values(&self) -> Vec<f64> {
        if self.steps == 1 {
            return vec![self.from];
        }
        // (a weighted mean of the ends: exact at both ends, and round values come out round)
        let n = (self.steps - 1) as f64;
        (0..self.steps)
            .map(|k| match k {
                0 => self.from,
                k if k + 1 == self.steps => self.to,
                k => (self.from * (n - k as f64) + self.to * k as f64) / n,
            })
            .collect()
    }
}

impl FromStr for ScaleGrid {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = |why: &str| format!("expected FROM:TO:STEPS (e.g. 0.2:1.4:13), {why}; got {s:?}");
        let parts: Vec<&str> = s.split(':').collect();
        let [from, to, steps] = parts[..] else {
            return Err(bad("three fields separated by `:`"));
        };
        let from: f64 = from.trim().parse().map_err(|_| bad("FROM a number"))?;
        let to: f64 = to.trim().parse().map_err(|_| bad("TO a number"))?;
        let steps: usize = steps.trim().parse().map_err(|_| bad("STEPS a whole number"))?;
        if !(from.is_finite() && to.is_finite() && from > 0.0 && to > 0.0) {
            return Err(bad("FROM and TO positive factors"));
        }
        if !(1..=1000).contains(&steps) || (steps == 1 && from != to) || (steps > 1 && !(to > from)) {
            return Err(bad("TO > FROM and STEPS in 2..=1000 (or FROM = TO with STEPS 1)"));
        }
        Ok(ScaleGrid { from, to, steps })
    }
}

/// One run of a limit sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Point {
    pub scale: f64,
    pub allocation: AllocationMode,
    pub status: String,
    pub settled: bool,
    pub segments: usize,
    pub segments_settled: usize,
    pub rms: Option<f64>,
    pub peak: Option<f64>,
    #[serde(rename = "final")]
    pub last: Option<f64>,
    pub worst_tail_ratio: Option<f64>,
    pub saturation_fraction: Option<f64>,
    pub limit_fraction: Option<f64>,
    pub error: Option<String>,
}

impl Point {
    fn of(row: Row) -> Self {
        Point {
            scale: row.limit_scale,
            allocation: row.allocation,
            status: row.status,
            settled: row.settled,
            segments: row.segments,
            segments_settled: row.segments_settled,
            rms: row.rms,
            peak: row.peak,
            last: row.last,
            worst_tail_ratio: row.worst_tail_ratio,
            saturation_fraction: row.saturation_fraction,
            limit_fraction: row.limit_fraction,
            error: row.error,
        }
    }
}

/// Where an allocation breaks down.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Breakdown {
    pub allocation: AllocationMode,
    /// the smallest factor such that the runs at it and at every larger factor of the grid
    /// settle (`None` when the run at TO does not settle)
    pub settles_down_to: Option<f64>,
    /// the smallest factor at which the run settles
    pub smallest_settling_scale: Option<f64>,
    /// whether settling is monotone in the factor (no settling run below a failing one)
    pub monotone: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitSweep {
    pub scenario: String,
    pub system: String,
    /// names of the controlled outputs
    pub outputs: Vec<String>,
    /// the plant's units, for the figure (not in `limits.json`)
    #[serde(skip)]
    pub physical_units: PhysicalUnits,
    /// the scenario's own limits (factor 1)
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub scales: Vec<f64>,
    /// sorted by allocation, then factor
    pub points: Vec<Point>,
    pub breakdown: Vec<Breakdown>,
}

const MODES: [AllocationMode; 2] = [AllocationMode::Fixed, AllocationMode::Qp];

/// The breakdown of one allocation's points, sorted by factor.
pub fn breakdown(allocation: AllocationMode, points: &[&Point]) -> Breakdown {
    let mut settles_down_to = None;
    for p in points.iter().rev() {
        if !p.settled {
            break;
        }
        settles_down_to = Some(p.scale);
    }
    let smallest_settling_scale = points.iter().find(|p| p.settled).map(|p| p.scale);
    Breakdown {
        allocation,
        settles_down_to,
        smallest_settling_scale,
        monotone: smallest_settling_scale == settles_down_to,
    }
}

/// Runs the sweep on `jobs` threads.
pub fn run(
    sc: &Scenario,
    grid: &ScaleGrid,
    solver: Option<SolverChoice>,
    jobs: usize,
    progress: &Progress,
) -> Result<LimitSweep, CampaignError> {
    let limits = &sc.config().limits;
    if !limits.any() {
        return Err(CampaignError::Input(format!(
            "{}: no actuator limits to scale; give the scenario a [limits] table",
            sc.path
        )));
    }
    let scales = grid.values();
    let work: Vec<(AllocationMode, f64)> = MODES.iter().flat_map(|&m| scales.iter().map(move |&s| (m, s))).collect();
    let bar = progress.runs(work.len() as u64, &format!("{} limits", sc.name));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| CampaignError::Input(format!("cannot start {jobs} worker threads: {e}")))?;
    let points: Vec<Point> = pool.install(|| {
        work.par_iter()
            .map(|&(mode, s)| {
                let text = scaled_text(sc, s, &format!("afc sweep {} --limit-scale: limits × {s}", sc.name));
                let name = format!("{}-limits{s}", sc.name);
                let outcome = scenario::parse(&name, &sc.path, &text).map_err(|e| e.to_string()).and_then(|v| {
                    run_metrics(
                        &v,
                        Overrides {
                            allocation: Some(mode),
                            solver,
                        },
                        &mut [],
                    )
                });
                let drawn = Drawn {
                    limit_scale: s,
                    parameters: Vec::new(),
                    events: Vec::new(),
                };
                if let Some(b) = &bar {
                    b.inc(1);
                }
                Point::of(Row::new(0, mode, &drawn, outcome))
            })
            .collect()
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let breakdown = MODES
        .iter()
        .map(|&m| breakdown(m, &points.iter().filter(|p| p.allocation == m).collect::<Vec<_>>()))
        .collect();
    let (system, outputs, physical_units) = sc
        .config()
        .system
        .plant()
        .map(|p| (p.name().to_string(), p.output_names(), p.physical_units()))
        .unwrap_or_default();
    Ok(LimitSweep {
        scenario: sc.name.clone(),
        system,
        outputs,
        physical_units,
        lower: limits.lower.clone(),
        upper: limits.upper.clone(),
        scales,
        points,
        breakdown,
    })
}

fn num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| format!("{x:?}"))
}

/// `limits.csv`: one line per run.
pub fn csv(r: &LimitSweep) -> String {
    let mut o = String::from(
        "scale,allocation,status,settled,segments,segments_settled,rms,peak,final,worst_tail_ratio,saturation_fraction,limit_fraction\n",
    );
    for p in &r.points {
        let _ = writeln!(
            o,
            "{:?},{},{},{},{},{},{},{},{},{},{},{}",
            p.scale,
            p.allocation.name(),
            p.status,
            p.settled,
            p.segments,
            p.segments_settled,
            num(p.rms),
            num(p.peak),
            num(p.last),
            num(p.worst_tail_ratio),
            num(p.saturation_fraction),
            num(p.limit_fraction)
        );
    }
    o
}

fn limits_text(r: &LimitSweep) -> String {
    let mut bounds: Vec<f64> = r.lower.iter().chain(&r.upper).copied().filter(|b| b.is_finite()).collect();
    bounds.sort_by(f64::total_cmp);
    bounds.dedup();
    let shown: Vec<String> = bounds.iter().map(|b| format!("{b}")).collect();
    shown.join(", ").replace('-', "\u{2212}")
}

/// The figure: RMS and peak error against the factor.
pub fn figure(r: &LimitSweep) -> Result<String, (String, f64, f64)> {
    let (lo, hi) = (r.scales[0], *r.scales.last().expect("at least one scale"));
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo * 0.9, hi * 1.1) };
    let PhysicalUnits {
        outputs: out_units,
        effort: effort_unit,
    } = r.physical_units;
    let norm_unit = norm_unit(out_units);
    let x = Axis {
        lo,
        hi,
        label: format!(
            "actuator limit scale (\u{d7} the scenario's limits: {}{})",
            limits_text(r),
            if effort_unit.is_empty() {
                String::new()
            } else {
                format!(" {effort_unit}")
            }
        ),
        ticks: crate::record::svg::linear_ticks(lo, hi, 10),
    };
    let mut panels = Vec::new();
    for (what, get) in [
        ("RMS error", (|p: &Point| p.rms) as fn(&Point) -> Option<f64>),
        ("peak error", |p: &Point| p.peak),
    ] {
        let mut vlo = f64::INFINITY;
        let mut vhi = f64::NEG_INFINITY;
        let mut lines = Vec::new();
        let mut rules = Vec::new();
        for (k, b) in r.breakdown.iter().enumerate() {
            let pts: Vec<&Point> = r
                .points
                .iter()
                .filter(|p| p.allocation == b.allocation && get(p).is_some())
                .collect();
            for p in &pts {
                let v = get(p).expect("filtered");
                vlo = vlo.min(v);
                vhi = vhi.max(v);
            }
            let color = PALETTE[k % PALETTE.len()];
            lines.push(Line {
                label: b.allocation.name().to_string(),
                color,
                dash: if k == 0 { None } else { Some("7 4") },
                points: pts.iter().map(|p| (p.scale, get(p).expect("filtered"))).collect(),
                markers: Some(pts.iter().map(|p| p.settled).collect()),
            });
            rules.push(Rule {
                at: b.settles_down_to.unwrap_or(hi),
                vertical: true,
                color,
                dash: Some("3 3"),
                label: Some(match b.settles_down_to {
                    Some(s) => format!("{} settles \u{2265} \u{d7}{s:.3}", b.allocation.name()),
                    None => format!("{} never settles", b.allocation.name()),
                }),
            });
        }
        if vlo > vhi {
            (vlo, vhi) = (1e-3, 1.0);
        }
        let mut panel = Panel::new(with_unit(what, norm_unit), Scale::log(vlo, vhi), lines);
        panel.rules = rules;
        panels.push(panel);
    }
    let chart = Chart {
        title: format!("{} \u{2014} limit sweep: where each allocation breaks down", r.scenario),
        subtitle: "error = \u{2016}y \u{2212} y_r\u{2016}\u{2082} \u{b7} filled marker: every segment settles \u{b7} hollow: a segment \
                   does not \u{b7} dotted line: the smallest scale from which on every run settles"
            .to_string(),
        x,
        shaded: Vec::<Shade>::new(),
        panels,
    };
    chart.render()
}

/// Writes `limits.csv`, `limits.json` and `limits.svg` into `out`.
pub fn write(_sc: &Scenario, r: &LimitSweep, out: &Path) -> Result<(), CampaignError> {
    let svg =
        figure(r).map_err(|(series, x, v)| CampaignError::Input(format!("limits.svg: cannot draw `{series}` at scale {x}: value {v}")))?;
    let mut json = serde_json::to_vec_pretty(r).expect("limit sweep serializes");
    json.push(b'\n');
    write_atomic(&out.join("limits.csv"), csv(r).as_bytes())?;
    write_atomic(&out.join("limits.json"), &json)?;
    write_atomic(&out.join("limits.svg"), svg.as_bytes())?;
    Ok(())
}

/// The table printed after a limit sweep.
pub fn table(r: &LimitSweep) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "limit sweep {} — limits {} scaled by {} factors",
        r.scenario,
        limits_text(r),
        r.scales.len()
    );
    let _ = writeln!(
        o,
        "\n{:>8}  {:>12} {:>12} {:>8}   {:>12} {:>12} {:>8}",
        "scale", "fixed rms", "fixed peak", "settles", "qp rms", "qp peak", "settles"
    );
    let e = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.4e}"));
    for &s in &r.scales {
        let at = |m: AllocationMode| r.points.iter().find(|p| p.allocation == m && p.scale == s);
        let cell = |p: Option<&Point>| match p {
            Some(p) => format!(
                "{:>12} {:>12} {:>8}",
                e(p.rms),
                e(p.peak),
                if p.status != "ok" {
                    "FAILED"
                } else if p.settled {
                    "yes"
                } else {
                    "no"
                }
            ),
            None => String::new(),
        };
        let _ = writeln!(
            o,
            "{s:>8.3}  {}   {}",
            cell(at(AllocationMode::Fixed)),
            cell(at(AllocationMode::Qp))
        );
    }
    let _ = writeln!(o);
    for b in &r.breakdown {
        let _ = writeln!(
            o,
            "{:<6} every segment settles down to scale {} (smallest settling scale {}{})",
            b.allocation.name(),
            b.settles_down_to
                .map_or("— (not even at the largest)".into(), |s| format!("{s:.3}")),
            b.smallest_settling_scale.map_or("—".into(), |s| format!("{s:.3}")),
            if b.monotone { "" } else { "; not monotone" }
        );
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_parse_and_hit_their_ends() {
        let g: ScaleGrid = "0.2:1.4:13".parse().unwrap();
        let v = g.values();
        assert_eq!(v.len(), 13);
        assert_eq!((v[0], v[12]), (0.2, 1.4));
        assert_eq!(v[8], 1.0);
        assert!(v.windows(2).all(|w| w[0] < w[1]));
        assert_eq!("1:1:1".parse::<ScaleGrid>().unwrap().values(), [1.0]);
        for bad in ["1:0.5:3", "0:1:3", "0.5:1", "0.5:1:1", "a:1:2", "0.5:1:0"] {
            assert!(bad.parse::<ScaleGrid>().is_err(), "{bad}");
        }
    }

    fn point(scale: f64, settled: bool) -> Point {
        Point {
            scale,
            allocation: AllocationMode::Qp,
            status: "ok".into(),
            settled,
            segments: 1,
            segments_settled: settled as usize,
            rms: Some(1.0),
            peak: Some(1.0),
            last: Some(1.0),
            worst_tail_ratio: Some(0.0),
            saturation_fraction: Some(0.0),
            limit_fraction: Some(0.0),
            error: None,
        }
    }

    #[test]
    fn the_breakdown_is_the_smallest_scale_from_which_on_every_run_settles() {
        let pts: Vec<Point> = [(0.5, true), (0.6, false), (0.7, true), (0.8, true)]
            .iter()
            .map(|&(s, ok)| point(s, ok))
            .collect();
        let refs: Vec<&Point> = pts.iter().collect();
        let b = breakdown(AllocationMode::Qp, &refs);
        assert_eq!(b.settles_down_to, Some(0.7));
        assert_eq!(b.smallest_settling_scale, Some(0.5));
        assert!(!b.monotone);
        let b = breakdown(AllocationMode::Qp, &refs[1..2]);
        assert_eq!((b.settles_down_to, b.smallest_settling_scale, b.monotone), (None, None, true));
    }
}
