//! The event log: a recorder that keeps the first few [`RunEvent`]s of a run as
//! [`EventEntry`]s, and counts them all by kind, for the run's summary. Its storage is
//! reserved at `begin`, so a run allocates only for the first few events.

use super::{RecordError, Recorder, RunInfo, StepView};
use crate::events::{EventEntry, RunEvent};

/// How many events the summary lists.
pub const SUMMARY_EVENTS: usize = 10;
/// How many solver fallbacks the summary lists (besides the first events).
pub const SUMMARY_FALLBACKS: usize = 5;

/// A recorder that keeps the first [`SUMMARY_EVENTS`] events and the first
/// [`SUMMARY_FALLBACKS`] solver fallbacks, and counts them all by kind.
#[derive(Debug, Default)]
pub struct EventLog {
    /// the bank's pattern names, for the messages
    patterns: Vec<String>,
    /// the first [`SUMMARY_EVENTS`] events of every kind, in order
    pub first: Vec<EventEntry>,
    /// the first [`SUMMARY_FALLBACKS`] solver fallbacks, in order
    pub first_fallbacks: Vec<EventEntry>,
    /// failures that started
    pub failures: u64,
    /// solver fallbacks, the ones counted but not listed included
    pub fallbacks: u64,
    /// every event
    pub total: u64,
}

impl Recorder for EventLog {
    fn begin(&mut self, info: &RunInfo) -> Result<(), RecordError> {
        self.patterns = info.patterns.iter().map(|p| p.name.clone()).collect();
        self.first = Vec::with_capacity(SUMMARY_EVENTS);
        self.first_fallbacks = Vec::with_capacity(SUMMARY_FALLBACKS);
        Ok(())
    }
    fn step(&mut self, _: &StepView<'_>) -> Result<(), RecordError> {
        Ok(())
    }
    fn event(&mut self, e: &RunEvent<'_>) -> Result<(), RecordError> {
        self.total += 1;
        match e {
            RunEvent::FailureStart { .. } => self.failures += 1,
            RunEvent::Fallback { .. } => self.fallbacks += 1,
            RunEvent::FallbacksNotListed { count, .. } => self.fallbacks += u64::from(*count),
            _ => {}
        }
        let entry = || EventEntry {
            t: e.t(),
            level: e.level(),
            kind: e.kind(),
            message: e.message(&self.patterns),
        };
        let fallback = matches!(e, RunEvent::Fallback { .. } | RunEvent::FallbacksNotListed { .. });
        if fallback && self.first_fallbacks.len() < SUMMARY_FALLBACKS {
            self.first_fallbacks.push(entry());
        }
        if self.first.len() < SUMMARY_EVENTS {
            self.first.push(entry());
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), RecordError> {
        Ok(())
    }
}
