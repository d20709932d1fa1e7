//! `campaign.json`: what defines a campaign's rows, so that a folder can be checked (shards
//! merged, a stopped campaign resumed) against the campaign that wrote it.

use super::shard::Shard;
use crate::control::AllocationMode;
use crate::scenario::SolverChoice;
use serde::{Deserialize, Serialize};

/// The format version of a campaign folder.
pub const FORMAT_VERSION: u32 = 1;

/// What `campaign.json` holds: everything that defines a campaign's rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// format version of the campaign folder
    pub afc_campaign: u32,
    /// the base scenario's name
    pub scenario: String,
    /// the base scenario's text (with its `[sweep]` table)
    pub scenario_text: String,
    /// seed of the draws
    pub seed: u64,
    /// draws of the whole campaign
    pub samples: u64,
    /// allocations every draw runs with
    pub allocations: Vec<AllocationMode>,
    /// the QP solver override
    pub solver: Option<SolverChoice>,
    /// worst cases kept per allocation
    pub worst: usize,
    /// `None` for a whole campaign (and for merged shards)
    pub shard: Option<Shard>,
}
