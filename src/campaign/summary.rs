//! `summary.json` of a campaign, and the table printed from it.
//!
//! Whether every run of the campaign completed (`status`), and its runs counted by how they
//! ended (`counts`: done, failed, interrupted, not started). Everything else is computed from
//! the completed runs only (ok or failed): an interrupted run says nothing about the
//! controller, so it is in no statistic and never a worst case.
//!
//! Per allocation: runs, failed runs, runs in which every segment settles (and their share),
//! and the distribution (min, p10, median, p90, max, mean; nearest rank) of the RMS and peak
//! tracking error over the runs that finished. Fixed against QP, over the draws run with both:
//! which one has the lower RMS and peak error, the median of the QP/fixed ratios, and which
//! of the two settle. The worst cases per allocation: failed runs first, then runs that do not
//! settle, then by RMS error, largest first (ties: lower draw first).

use super::manifest::Manifest;
use super::row::Row;
use super::run::{RunCounts, RunStatus, SweepStatus};
use crate::control::AllocationMode;
use serde::Serialize;
use std::fmt::Write as _;

/// Nearest-rank percentiles and the mean of a set of values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Distribution {
    /// the smallest value
    pub min: f64,
    /// the 10th percentile
    pub p10: f64,
    /// the median
    pub median: f64,
    /// the 90th percentile
    pub p90: f64,
    /// the largest value
    pub max: f64,
    /// the mean
    pub mean: f64,
}

impl Distribution {
    /// Nearest-rank percentiles of the values (`None` for none).
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let pct = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Distribution {
            min: v[0],
            p10: pct(0.1),
            median: pct(0.5),
            p90: pct(0.9),
            max: v[v.len() - 1],
            mean: values.iter().sum::<f64>() / values.len() as f64,
        })
    }
}

/// The completed runs of one allocation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AllocationStats {
    /// the allocation
    pub allocation: AllocationMode,
    /// completed runs (ok or failed)
    pub runs: usize,
    /// runs that failed
    pub failed: usize,
    /// runs in which every segment settles
    pub settled: usize,
    /// settled / runs (failed runs count as not settled)
    pub settled_share: f64,
    /// the RMS error over the runs that finished
    pub rms: Option<Distribution>,
    /// the peak error over the runs that finished
    pub peak: Option<Distribution>,
}

/// Fixed against QP on the same draws.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FixedVsQp {
    /// draws run with both allocations, both finished
    pub draws: usize,
    /// of those, draws where QP has the lower RMS error
    pub qp_lower_rms: usize,
    /// draws where fixed has the lower RMS error
    pub fixed_lower_rms: usize,
    /// draws where QP has the lower peak error
    pub qp_lower_peak: usize,
    /// draws where fixed has the lower peak error
    pub fixed_lower_peak: usize,
    /// median over the draws of qp rms / fixed rms
    pub median_rms_ratio: Option<f64>,
    /// median over the draws of qp peak / fixed peak
    pub median_peak_ratio: Option<f64>,
    /// over every draw whose two runs completed (failed runs count as not settled)
    pub both_settle: usize,
    /// draws where only the fixed run settles
    pub only_fixed_settles: usize,
    /// draws where only the QP run settles
    pub only_qp_settles: usize,
    /// draws where neither settles
    pub neither_settles: usize,
}

/// One of the worst runs of an allocation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstCase {
    /// the allocation
    pub allocation: AllocationMode,
    /// the draw
    pub draw: u64,
    /// `ok` or `failed` (an interrupted run is never a worst case)
    pub status: RunStatus,
    /// every segment settles
    pub settled: bool,
    /// RMS error
    pub rms: Option<f64>,
    /// peak error
    pub peak: Option<f64>,
    /// error at the last step
    #[serde(rename = "final")]
    pub last: Option<f64>,
    /// see [`super::run::RunOutcome::worst_tail_ratio`]
    pub worst_tail_ratio: Option<f64>,
    /// the scenario file, relative to the campaign folder
    pub file: String,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignSummary {
    /// the base scenario's name
    pub scenario: String,
    /// seed of the draws
    pub seed: u64,
    /// draws of the whole campaign
    pub samples: u64,
    /// the shard these rows are of (`None`: the whole campaign)
    pub shard: Option<super::shard::Shard>,
    /// `completed`, or `interrupted` (runs were stopped or never started)
    pub status: SweepStatus,
    /// the runs by how they ended
    pub counts: RunCounts,
    /// rows written (completed and interrupted runs)
    pub runs: usize,
    /// per allocation, over the completed runs
    pub allocations: Vec<AllocationStats>,
    /// fixed against QP, when both ran
    pub fixed_vs_qp: Option<FixedVsQp>,
    /// the worst completed runs per allocation
    pub worst: Vec<WorstCase>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    Distribution::of(&v).map(|_| {
        v.sort_by(f64::total_cmp);
        v[(v.len().div_ceil(2)).max(1) - 1]
    })
}

/// The summary of sorted rows.
pub fn summarize(m: &Manifest, all_rows: &[Row]) -> CampaignSummary {
    let counts = RunCounts::of(m.runs().len(), all_rows.iter().map(|r| r.outcome.status));
    let completed: Vec<Row> = all_rows.iter().filter(|r| r.outcome.status.completed()).cloned().collect();
    let rows = &completed[..];
    let allocations = m
        .allocations
        .iter()
        .map(|&a| {
            let of: Vec<&Row> = rows.iter().filter(|r| r.allocation == a).collect();
            let ok: Vec<&&Row> = of.iter().filter(|r| r.outcome.rms.is_some()).collect();
            let settled = of.iter().filter(|r| r.outcome.settled).count();
            AllocationStats {
                allocation: a,
                runs: of.len(),
                failed: of.len() - ok.len(),
                settled,
                settled_share: if of.is_empty() { 0.0 } else { settled as f64 / of.len() as f64 },
                rms: Distribution::of(&ok.iter().filter_map(|r| r.outcome.rms).collect::<Vec<_>>()),
                peak: Distribution::of(&ok.iter().filter_map(|r| r.outcome.peak).collect::<Vec<_>>()),
            }
        })
        .collect();
    let fixed_vs_qp = (m.allocations.contains(&AllocationMode::Fixed) && m.allocations.contains(&AllocationMode::Qp)).then(|| {
        let mut s = FixedVsQp {
            draws: 0,
            qp_lower_rms: 0,
            fixed_lower_rms: 0,
            qp_lower_peak: 0,
            fixed_lower_peak: 0,
            median_rms_ratio: None,
            median_peak_ratio: None,
            both_settle: 0,
            only_fixed_settles: 0,
            only_qp_settles: 0,
            neither_settles: 0,
        };
        let (mut rms_ratio, mut peak_ratio) = (Vec::new(), Vec::new());
        for f in rows.iter().filter(|r| r.allocation == AllocationMode::Fixed) {
            let Some(q) = rows.iter().find(|r| r.draw == f.draw && r.allocation == AllocationMode::Qp) else {
                continue;
            };
            match (f.outcome.settled, q.outcome.settled) {
                (true, true) => s.both_settle += 1,
                (true, false) => s.only_fixed_settles += 1,
                (false, true) => s.only_qp_settles += 1,
                (false, false) => s.neither_settles += 1,
            }
            if let (Some(fr), Some(qr), Some(fp), Some(qpk)) = (f.outcome.rms, q.outcome.rms, f.outcome.peak, q.outcome.peak) {
                s.draws += 1;
                s.qp_lower_rms += (qr < fr) as usize;
                s.fixed_lower_rms += (fr < qr) as usize;
                s.qp_lower_peak += (qpk < fp) as usize;
                s.fixed_lower_peak += (fp < qpk) as usize;
                if fr > 0.0 {
                    rms_ratio.push(qr / fr);
                }
                if fp > 0.0 {
                    peak_ratio.push(qpk / fp);
                }
            }
        }
        s.median_rms_ratio = median(rms_ratio);
        s.median_peak_ratio = median(peak_ratio);
        s
    });
    let mut worst = Vec::new();
    for &a in &m.allocations {
        let mut of: Vec<&Row> = rows.iter().filter(|r| r.allocation == a).collect();
        // failed first, then not settled, then larger rms; then lower draw
        of.sort_by(|x, y| {
            let key = |r: &Row| (r.outcome.status == RunStatus::Ok, r.outcome.settled);
            key(x)
                .cmp(&key(y))
                .then(
                    y.outcome
                        .rms
                        .unwrap_or(f64::INFINITY)
                        .total_cmp(&x.outcome.rms.unwrap_or(f64::INFINITY)),
                )
                .then(x.draw.cmp(&y.draw))
        });
        worst.extend(of.into_iter().take(m.worst).map(|r| WorstCase {
            allocation: a,
            draw: r.draw,
            status: r.outcome.status,
            settled: r.outcome.settled,
            rms: r.outcome.rms,
            peak: r.outcome.peak,
            last: r.outcome.last,
            worst_tail_ratio: r.outcome.worst_tail_ratio,
            file: String::new(),
        }));
    }
    CampaignSummary {
        scenario: m.scenario.clone(),
        seed: m.seed,
        samples: m.samples,
        shard: m.shard,
        status: counts.status(),
        counts,
        runs: all_rows.len(),
        allocations,
        fixed_vs_qp,
        worst,
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "—".into(), |x| format!("{x:.4e}"))
}

/// The summary as a table for the terminal.
pub fn table(s: &CampaignSummary) -> String {
    let mut o = String::new();
    let shard = s.shard.map(|sh| format!(", shard {sh}")).unwrap_or_default();
    let _ = writeln!(
        o,
        "campaign {} — seed {}, {} draws{shard}, {} runs",
        s.scenario, s.seed, s.samples, s.runs
    );
    if s.status == SweepStatus::Interrupted {
        let _ = writeln!(o, "{} (statistics of the completed runs)", s.counts.line());
    }
    let _ = write!(o, "\n{:<36}", "");
    for a in &s.allocations {
        let _ = write!(o, "{:>14}", a.allocation.name());
    }
    o.push('\n');
    let mut row = |label: &str, f: &dyn Fn(&AllocationStats) -> String| {
        let _ = write!(o, "{label:<36}");
        for a in &s.allocations {
            let _ = write!(o, "{:>14}", f(a));
        }
        o.push('\n');
    };
    row("runs / failed", &|a| format!("{}/{}", a.runs, a.failed));
    row("every segment settles", &|a| format!("{:.1} %", 100.0 * a.settled_share));
    row("rms error median", &|a| opt(a.rms.as_ref().map(|d| d.median)));
    row("rms error p90", &|a| opt(a.rms.as_ref().map(|d| d.p90)));
    row("rms error max", &|a| opt(a.rms.as_ref().map(|d| d.max)));
    row("peak error median", &|a| opt(a.peak.as_ref().map(|d| d.median)));
    row("peak error p90", &|a| opt(a.peak.as_ref().map(|d| d.p90)));
    row("peak error max", &|a| opt(a.peak.as_ref().map(|d| d.max)));
    if let Some(c) = &s.fixed_vs_qp {
        let _ = writeln!(o, "\nfixed vs QP on the same {} draws:", c.draws);
        let _ = writeln!(
            o,
            "  lower rms: qp {} / fixed {}; lower peak: qp {} / fixed {}",
            c.qp_lower_rms, c.fixed_lower_rms, c.qp_lower_peak, c.fixed_lower_peak
        );
        let _ = writeln!(
            o,
            "  median qp/fixed: rms {}, peak {}",
            c.median_rms_ratio.map_or("—".into(), |v| format!("{v:.3}")),
            c.median_peak_ratio.map_or("—".into(), |v| format!("{v:.3}"))
        );
        let _ = writeln!(
            o,
            "  settle: both {}, only fixed {}, only qp {}, neither {}",
            c.both_settle, c.only_fixed_settles, c.only_qp_settles, c.neither_settles
        );
    }
    if !s.worst.is_empty() {
        let _ = writeln!(o, "\nworst cases (rerun with `afc run <folder>/<file>`):");
        for w in &s.worst {
            let _ = writeln!(
                o,
                "  {:<6} draw {:>5}  {:<7} rms {}  peak {}  tail/peak {}  {}",
                w.allocation.name(),
                w.draw,
                if w.status != RunStatus::Ok {
                    "FAILED"
                } else if w.settled {
                    "settles"
                } else {
                    "stays"
                },
                opt(w.rms),
                opt(w.peak),
                w.worst_tail_ratio.map_or("—".into(), |v| format!("{v:.2}")),
                w.file
            );
        }
    }
    o
}
