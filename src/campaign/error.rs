//! Why a campaign, a limit sweep or a merge could not be run or written.
//!
//! Every variant but [`CampaignError::Record`] is bad input (exit code 2): the scenario, the
//! options, or the folders given. Each message names what was wrong (the file, the option,
//! the shard folder) and what was expected.

use super::shard::{Shard, SlurmShardError};
use crate::record::RecordError;
use crate::scenario::ScenarioError;
use std::path::PathBuf;

/// Why a campaign could not be run or written.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// the scenario has no `[sweep]` table to draw from
    #[error("{scenario}: no [sweep] table; a campaign draws its variants from the ranges in [sweep] (see docs/scenarios.md)")]
    NoSweepTable {
        /// the scenario's path
        scenario: String,
    },
    /// a limit sweep of a scenario without actuator limits
    #[error("{scenario}: no actuator limits to scale; give the scenario a [limits] table")]
    NoLimits {
        /// the scenario's path
        scenario: String,
    },
    /// `--samples 0`
    #[error("--samples: expected at least 1 draw")]
    NoSamples,
    /// an empty list of allocations
    #[error("expected at least one allocation")]
    NoAllocations,
    /// `--jobs 0`
    #[error("--jobs: expected at least 1")]
    NoJobs,
    /// neither `--samples` nor `--limit-scale`
    #[error("expected --samples N (variants to draw from [sweep]) or --limit-scale FROM:TO:STEPS")]
    NothingToRun,
    /// `--limit-scale` together with options of a campaign of draws
    #[error("--limit-scale runs a grid of limit scales, not draws: drop --samples and --shard")]
    LimitScaleWithDraws,
    /// the Slurm array variables do not make a shard
    #[error(transparent)]
    SlurmShard(#[from] SlurmShardError),
    /// the worker threads could not be started
    #[error("cannot start {jobs} worker threads: {source}")]
    Threads {
        /// threads asked for
        jobs: usize,
        /// what the thread pool said
        source: rayon::ThreadPoolBuildError,
    },
    /// the limit sweep's figure cannot show a value (not positive on its log scale)
    #[error("limits.svg: cannot draw `{series}` at scale {scale}: value {value}")]
    Figure {
        /// the series of the figure
        series: String,
        /// the limit scale of the value
        scale: f64,
        /// the value that cannot be drawn
        value: f64,
    },
    /// a campaign file cannot be read
    #[error("{}: cannot read: {source}", .path.display())]
    Unreadable {
        /// the file
        path: PathBuf,
        /// why
        source: std::io::Error,
    },
    /// a campaign file does not hold what a campaign writes
    #[error("{}: not a campaign file: {source}", .path.display())]
    NotACampaignFile {
        /// the file
        path: PathBuf,
        /// where the JSON does not fit
        source: serde_json::Error,
    },
    /// a campaign folder of another format version
    #[error("{}: campaign format {found} (this afc reads {expected})", .dir.display())]
    Format {
        /// the campaign folder
        dir: PathBuf,
        /// the folder's format version
        found: u32,
        /// the version this afc reads and writes
        expected: u32,
    },
    /// a whole campaign given to merge
    #[error("{}: not a shard (a whole campaign); nothing to merge", .dir.display())]
    NotAShard {
        /// the campaign folder
        dir: PathBuf,
    },
    /// no shard folder given to merge
    #[error("expected at least one shard folder")]
    NoShards,
    /// two shard folders of different campaigns
    #[error(
        "{} and {}: shards of different campaigns (scenario, seed, samples, allocations, solver, worst or shard count differ)",
        .first.display(),
        .other.display()
    )]
    DifferentCampaigns {
        /// the first shard folder
        first: PathBuf,
        /// the one that differs from it
        other: PathBuf,
    },
    /// the same shard given twice
    #[error("{} and {}: both are shard {shard}", .first.display(), .other.display())]
    DuplicateShard {
        /// the first folder of the shard
        first: PathBuf,
        /// the second
        other: PathBuf,
        /// the shard both hold
        shard: Shard,
    },
    /// a shard's rows include a draw of another shard
    #[error("{}: draw {draw} is not one of shard {shard}", .dir.display())]
    ForeignDraw {
        /// the shard folder
        dir: PathBuf,
        /// the draw
        draw: u64,
        /// the folder's shard
        shard: Shard,
    },
    /// a shard's rows are not the runs of its draws
    #[error("{}: {rows} rows, expected {expected} (the shard is incomplete or was changed)", .dir.display())]
    RowCount {
        /// the shard folder
        dir: PathBuf,
        /// rows found
        rows: usize,
        /// rows of the shard's draws
        expected: usize,
    },
    /// shards missing from a merge
    #[error("missing shard(s) {} of {count}; pass every shard folder", join(.missing))]
    MissingShards {
        /// the indices of the shards not given
        missing: Vec<u64>,
        /// the shard count
        count: u64,
    },
    /// a run in two shards
    #[error("a run appears twice across the shards")]
    DuplicateRun,
    /// the scenario text stored in the shards no longer validates
    #[error("the shards' scenario no longer validates: {0}")]
    StoredScenario(ScenarioError),
    /// an output could not be written
    #[error(transparent)]
    Record(#[from] RecordError),
}

fn join(v: &[u64]) -> String {
    v.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
}

impl CampaignError {
    /// Whether this is bad input (exit code 2) rather than an output that failed (exit 1).
    pub fn is_input(&self) -> bool {
        !matches!(self, CampaignError::Record(_))
    }
}
