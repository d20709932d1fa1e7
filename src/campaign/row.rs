//! One row of a campaign: a draw run with one allocation, what the draw chose and how the
//! run ended. `runs.json` holds the rows as they are; `runs.csv` as columns
//! ([`super::runs_csv`]).

use super::draw::{Drawn, DrawnEvent};
use super::run::RunOutcome;
use crate::control::AllocationMode;
use serde::{Deserialize, Serialize};

/// One run of a campaign: a draw with one allocation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// the draw's index, 0 … samples − 1
    pub draw: u64,
    /// the allocation it ran with
    pub allocation: AllocationMode,
    /// the factor on every actuator limit
    pub limit_scale: f64,
    /// the drawn `[system]` values, in key order
    pub parameters: Vec<(String, f64)>,
    /// the drawn failure events
    pub events: Vec<DrawnEvent>,
    /// how the run ended
    #[serde(flatten)]
    pub outcome: RunOutcome,
}

impl Row {
    /// The row of draw `draw` (which chose `drawn`) run with `allocation`.
    pub fn new(draw: u64, allocation: AllocationMode, drawn: &Drawn, outcome: RunOutcome) -> Self {
        Row {
            draw,
            allocation,
            limit_scale: drawn.limit_scale,
            parameters: drawn.parameters.clone(),
            events: drawn.events.clone(),
            outcome,
        }
    }
}

/// Sorts rows by draw, then allocation (the order of every campaign file).
pub fn sort_rows(rows: &mut [Row]) {
    rows.sort_by(|a, b| (a.draw, a.allocation.name()).cmp(&(b.draw, b.allocation.name())));
}
