//! Fault-injection campaigns: `afc sweep` (see docs/campaigns.md).
//!
//! A campaign draws `samples` variants of a scenario from its `[sweep]` ranges
//! ([`draw`]), runs each with every requested allocation (in parallel, metrics only), and
//! writes into its folder:
//!
//! * `campaign.json`: what was run (the base scenario's text, seed, samples, allocations,
//!   shard), so that shards can be checked and merged;
//! * `runs.csv`, `runs.json`: one row per run (draw × allocation), sorted by draw then
//!   allocation: the drawn values and the run's summary metrics (columns in
//!   docs/campaigns.md);
//! * `summary.json`: per allocation the share of runs in which every segment settles and the
//!   distributions of RMS and peak error, fixed against QP on the same draws, the worst cases;
//! * `worst/<allocation>-draw<i>.toml`: each worst case as a complete scenario that `afc run`
//!   reproduces.
//!
//! Nothing in these files depends on the number of threads, on sharding or on wall-clock
//! time: the same seed gives the same bytes, and merged shards ([`merge`]) the same bytes as
//! the unsharded campaign.
//!
//! A segment *settles* when its `settling_time_s` is not null and at most 90 % of the
//! segment's length: the error is inside its band (5 % of the segment's peak, or 1e-3) over at
//! least the segment's last 10 %.

pub mod cli;
pub mod draw;
pub mod limit_sweep;
pub mod merge;
pub mod shard;
pub mod summary;

use crate::control::AllocationMode;
use crate::metrics::Summary;
use crate::record::{write_atomic, RecordError, Recorder};
use crate::scenario::{self, sweep::SweepConfig, Overrides, Scenario, SolverChoice};
use draw::{Drawn, DrawnEvent};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use shard::Shard;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why a campaign could not be run or written.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// bad input: the scenario, the options, the folders to merge (exit code 2)
    #[error("{0}")]
    Input(String),
    /// an output could not be written
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// What `campaign.json` holds: everything that defines a campaign's rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// format version of the campaign folder
    pub afc_campaign: u32,
    pub scenario: String,
    pub scenario_text: String,
    pub seed: u64,
    pub samples: u64,
    pub allocations: Vec<AllocationMode>,
    pub solver: Option<SolverChoice>,
    /// worst cases kept per allocation
    pub worst: usize,
    /// `None` for a whole campaign (and for merged shards)
    pub shard: Option<Shard>,
}

pub const FORMAT_VERSION: u32 = 1;

/// One run of a campaign: a draw with one allocation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub draw: u64,
    pub allocation: AllocationMode,
    pub limit_scale: f64,
    pub parameters: Vec<(String, f64)>,
    pub events: Vec<DrawnEvent>,
    /// `ok`, or `failed` (the run stopped: `error` says why)
    pub status: String,
    /// every segment settles (false for a failed run)
    pub settled: bool,
    pub segments: usize,
    pub segments_settled: usize,
    pub rms: Option<f64>,
    pub peak: Option<f64>,
    #[serde(rename = "final")]
    pub last: Option<f64>,
    /// the largest over segments of (peak over the segment's last 10 %) / (segment peak)
    pub worst_tail_ratio: Option<f64>,
    /// the longest settling time over segments (null when a segment does not settle)
    pub max_settling_time_s: Option<f64>,
    pub saturation_fraction: Option<f64>,
    pub limit_fraction: Option<f64>,
    pub force_error_rms: Option<f64>,
    pub solver_fallbacks: Option<u64>,
    pub estimates_inside_boxes: Option<bool>,
    pub error: Option<String>,
}

/// Whether a segment of a summary settles (see the [module docs](self)).
pub fn segment_settles(g: &crate::metrics::Segment) -> bool {
    g.settling_time_s.is_some_and(|t| t <= 0.9 * (g.end_s - g.start_s))
}

impl Row {
    fn new(draw: u64, allocation: AllocationMode, drawn: &Drawn, outcome: Result<Summary, String>) -> Self {
        let mut row = Row {
            draw,
            allocation,
            limit_scale: drawn.limit_scale,
            parameters: drawn.parameters.clone(),
            events: drawn.events.clone(),
            status: "ok".into(),
            settled: false,
            segments: 0,
            segments_settled: 0,
            rms: None,
            peak: None,
            last: None,
            worst_tail_ratio: None,
            max_settling_time_s: None,
            saturation_fraction: None,
            limit_fraction: None,
            force_error_rms: None,
            solver_fallbacks: None,
            estimates_inside_boxes: None,
            error: None,
        };
        match outcome {
            Err(e) => {
                row.status = "failed".into();
                row.error = Some(e);
            }
            Ok(s) => {
                row.segments = s.segments.len();
                row.segments_settled = s.segments.iter().filter(|g| segment_settles(g)).count();
                row.settled = row.segments_settled == row.segments;
                row.rms = Some(s.tracking.rms);
                row.peak = Some(s.tracking.peak);
                row.last = Some(s.tracking.last);
                row.worst_tail_ratio = Some(
                    s.segments
                        .iter()
                        .map(|g| if g.peak > 0.0 { g.tail_peak / g.peak } else { 0.0 })
                        .fold(0.0, f64::max),
                );
                row.max_settling_time_s = s
                    .segments
                    .iter()
                    .map(|g| g.settling_time_s)
                    .try_fold(0.0f64, |acc, t| t.map(|t| acc.max(t)));
                row.saturation_fraction = Some(s.saturation_fraction);
                row.limit_fraction = Some(s.limit_fraction);
                row.force_error_rms = Some(s.force_error_rms);
                row.solver_fallbacks = Some(s.solver_fallbacks);
                row.estimates_inside_boxes = Some(s.estimates_inside_boxes);
            }
        }
        row
    }
}

/// Runs one configuration of a scenario with the metrics recorder (plus `extra` observers)
/// and returns its summary, or why it stopped.
pub fn run_metrics(sc: &Scenario, ov: Overrides, extra: &mut [&mut dyn Recorder]) -> Result<Summary, String> {
    let mut built = sc.build(ov).map_err(|e| e.to_string())?;
    let outcome = {
        let mut recorders: Vec<&mut dyn Recorder> = vec![&mut built.metrics];
        for r in extra.iter_mut() {
            recorders.push(&mut **r);
        }
        built.simulation.run(&built.info, &mut recorders)
    }
    .map_err(|e| format!("{} ({}): {e}", sc.path, sc.mode(ov)))?;
    let mut s = built.metrics.summary(built.patterns_left_out.clone());
    s.wall_time_s = outcome.wall_time_s;
    Ok(s)
}

/// A campaign ready to run.
pub struct Campaign {
    pub base: Scenario,
    pub sweep: SweepConfig,
    pub manifest: Manifest,
}

impl Campaign {
    /// Checks that the scenario has a `[sweep]` table and the options make sense.
    pub fn new(base: Scenario, manifest: Manifest) -> Result<Self, CampaignError> {
        let Some(sweep) = base.config().sweep.clone() else {
            return Err(CampaignError::Input(format!(
                "{}: no [sweep] table; a campaign draws its variants from the ranges in [sweep] (see docs/scenarios.md)",
                base.path
            )));
        };
        if manifest.samples == 0 {
            return Err(CampaignError::Input("--samples: expected at least 1 draw".into()));
        }
        if manifest.allocations.is_empty() {
            return Err(CampaignError::Input("expected at least one allocation".into()));
        }
        Ok(Campaign { base, sweep, manifest })
    }

    /// The draws this campaign (or shard) runs.
    pub fn draws(&self) -> Vec<u64> {
        (0..self.manifest.samples)
            .filter(|&i| self.manifest.shard.is_none_or(|s| s.has(i)))
            .collect()
    }

    /// What draw `i` chose.
    pub fn drawn(&self, i: u64) -> Drawn {
        draw::draw(&self.sweep, self.base.config().timing.duration, self.manifest.seed, i)
    }

    fn note(&self, i: u64) -> String {
        format!("afc sweep {}: seed {}, draw {i}", self.manifest.scenario, self.manifest.seed)
    }

    /// The scenario file of draw `i` (with `[allocation] mode` set when `mode` is given).
    pub fn variant_text(&self, i: u64, drawn: &Drawn, mode: Option<AllocationMode>) -> String {
        draw::variant_text(&self.base, drawn, mode, &self.note(i))
    }

    /// Runs draw `i` with `mode`.
    fn run_one(&self, i: u64, mode: AllocationMode) -> Row {
        let drawn = self.drawn(i);
        let text = self.variant_text(i, &drawn, None);
        let name = format!("{}-draw{i}", self.base.name);
        let outcome = scenario::parse(&name, &format!("{name}.toml"), &text)
            .map_err(|e| format!("drawn variant is not a valid scenario: {e}"))
            .and_then(|sc| {
                let ov = Overrides {
                    allocation: Some(mode),
                    solver: self.manifest.solver,
                };
                run_metrics(&sc, ov, &mut [])
            });
        Row::new(i, mode, &drawn, outcome)
    }

    /// Runs every (draw, allocation) of this campaign on `jobs` threads; `done` is called
    /// after each run. Rows come back sorted by draw, then allocation.
    pub fn run(&self, jobs: usize, done: &(dyn Fn() + Sync)) -> Result<Vec<Row>, CampaignError> {
        let work: Vec<(u64, AllocationMode)> = self
            .draws()
            .into_iter()
            .flat_map(|i| self.manifest.allocations.iter().map(move |&m| (i, m)))
            .collect();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs.max(1))
            .build()
            .map_err(|e| CampaignError::Input(format!("cannot start {jobs} worker threads: {e}")))?;
        let mut rows: Vec<Row> = pool.install(|| {
            work.par_iter()
                .map(|&(i, m)| {
                    let row = self.run_one(i, m);
                    done();
                    row
                })
                .collect()
        });
        sort_rows(&mut rows);
        Ok(rows)
    }
}

pub fn sort_rows(rows: &mut [Row]) {
    rows.sort_by(|a, b| (a.draw, a.allocation.name()).cmp(&(b.draw, b.allocation.name())));
}

// ---------------------------------------------------------------------------------------
// output

/// A number in its shortest round-trip form (empty when absent).
fn num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| format!("{x:?}"))
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The columns of `runs.csv` for a campaign whose variants have up to `events` failure
/// events and these drawn parameters.
pub fn csv_columns(events: usize, parameters: &[String]) -> Vec<String> {
    let mut c: Vec<String> = ["draw", "allocation", "status", "limit_scale"].map(String::from).to_vec();
    c.extend(parameters.iter().map(|p| format!("param_{p}")));
    c.push("events".into());
    for k in 1..=events {
        for f in ["units", "start", "end", "signals", "values"] {
            c.push(format!("e{k}_{f}"));
        }
    }
    c.extend(
        [
            "settled",
            "segments",
            "segments_settled",
            "rms",
            "peak",
            "final",
            "worst_tail_ratio",
            "max_settling_time_s",
            "saturation_fraction",
            "limit_fraction",
            "force_error_rms",
            "solver_fallbacks",
            "estimates_inside_boxes",
            "error",
        ]
        .map(String::from),
    );
    c
}

/// `runs.csv`: a header and one line per row (see [`csv_columns`]).
pub fn runs_csv(rows: &[Row], events: usize, parameters: &[String]) -> String {
    let mut out = csv_columns(events, parameters).join(",");
    out.push('\n');
    let join = |v: Vec<String>| v.join(" ");
    for r in rows {
        let mut f: Vec<String> = vec![
            r.draw.to_string(),
            r.allocation.name().into(),
            r.status.clone(),
            num(Some(r.limit_scale)),
        ];
        for p in parameters {
            f.push(num(r.parameters.iter().find(|(k, _)| k == p).map(|(_, v)| *v)));
        }
        f.push(r.events.len().to_string());
        for k in 0..events {
            match r.events.get(k) {
                Some(e) => {
                    f.push(join(e.units.iter().map(|u| u.to_string()).collect()));
                    f.push(num(Some(e.start)));
                    f.push(num(e.end));
                    f.push(join(e.signals.iter().map(|s| s.name().to_string()).collect()));
                    f.push(join(e.values.iter().map(|v| format!("{v:?}")).collect()));
                }
                None => f.extend(std::iter::repeat_n(String::new(), 5)),
            }
        }
        f.push(r.settled.to_string());
        f.push(r.segments.to_string());
        f.push(r.segments_settled.to_string());
        for v in [r.rms, r.peak, r.last, r.worst_tail_ratio, r.max_settling_time_s] {
            f.push(num(v));
        }
        for v in [r.saturation_fraction, r.limit_fraction, r.force_error_rms] {
            f.push(num(v));
        }
        f.push(r.solver_fallbacks.map_or_else(String::new, |v| v.to_string()));
        f.push(r.estimates_inside_boxes.map_or_else(String::new, |v| v.to_string()));
        f.push(r.error.clone().unwrap_or_default());
        let line: Vec<String> = f.iter().map(|s| csv_field(s)).collect();
        let _ = writeln!(out, "{}", line.join(","));
    }
    out
}

fn json_bytes<T: Serialize>(v: &T) -> Vec<u8> {
    let mut b = serde_json::to_vec_pretty(v).expect("campaign data serializes");
    b.push(b'\n');
    b
}

/// Writes a campaign's folder from its rows: `campaign.json`, `runs.csv`, `runs.json`,
/// `summary.json` and `worst/` (stale `worst/*-draw*.toml` of an earlier campaign in the same
/// folder are removed). Returns the summary.
pub fn write_results(c: &Campaign, rows: &[Row], out: &Path) -> Result<summary::CampaignSummary, CampaignError> {
    let params: Vec<String> = c.sweep.parameters.iter().map(|(k, _)| k.clone()).collect();
    let mut summary = summary::summarize(&c.manifest, rows);
    let worst_dir = out.join("worst");
    let mut files: Vec<(PathBuf, String)> = Vec::new();
    for w in &mut summary.worst {
        let name = format!("{}-draw{:05}.toml", w.allocation.name(), w.draw);
        let drawn = c.drawn(w.draw);
        files.push((worst_dir.join(&name), c.variant_text(w.draw, &drawn, Some(w.allocation))));
        w.file = format!("worst/{name}");
    }
    write_atomic(&out.join("campaign.json"), &json_bytes(&c.manifest))?;
    write_atomic(&out.join("runs.csv"), runs_csv(rows, c.sweep.events.1, &params).as_bytes())?;
    write_atomic(&out.join("runs.json"), &json_bytes(&rows))?;
    if let Ok(old) = std::fs::read_dir(&worst_dir) {
        for e in old.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.contains("-draw") && n.ends_with(".toml") && !files.iter().any(|(p, _)| p.ends_with(&n)) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    for (p, text) in &files {
        write_atomic(p, text.as_bytes())?;
    }
    write_atomic(&out.join("summary.json"), &json_bytes(&summary))?;
    Ok(summary)
}
