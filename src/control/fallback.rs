//! The bank's record of the QP solves that fell back (clip and re-fix) at one control step.
//!
//! The bank reports a step's fallbacks in its [`StepStats`](super::StepStats) as a
//! [`FallbackLog`]: a fixed-capacity record of the step's first [`FALLBACK_LOG_LEN`] fallbacks
//! (pattern, Clarabel status, iterations), so that reporting one allocates nothing on the
//! control step; further fallbacks of the same step are only counted
//! (`StepStats::fallbacks`).

use afc_allocation::ClarabelStatus;

/// How many fallbacks of one control step are reported individually.
pub const FALLBACK_LOG_LEN: usize = 4;

/// One QP solve that fell back (clip and re-fix), as the bank saw it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FallbackRecord {
    /// the compensator's index in the bank (the pattern's position in `RunInfo::patterns`)
    pub pattern: u32,
    /// Clarabel's status on the solve's last stage (`None` if Clarabel did not run)
    pub status: Option<ClarabelStatus>,
    /// Clarabel's iterations over both stages
    pub iterations: u32,
}

/// The first [`FALLBACK_LOG_LEN`] fallbacks of a control step; no allocation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FallbackLog {
    len: u8,
    records: [FallbackRecord; FALLBACK_LOG_LEN],
}

impl FallbackLog {
    /// Records a fallback if there is room (the caller counts every fallback anyway).
    #[inline]
    pub fn push(&mut self, pattern: usize, status: Option<ClarabelStatus>, iterations: u32) {
        if (self.len as usize) < FALLBACK_LOG_LEN {
            self.records[self.len as usize] = FallbackRecord {
                pattern: pattern as u32,
                status,
                iterations,
            };
            self.len += 1;
        }
    }

    /// The fallbacks recorded, in the order they happened.
    pub fn records(&self) -> &[FallbackRecord] {
        &self.records[..self.len as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fallback_log_keeps_the_first_few() {
        let mut log = FallbackLog::default();
        assert!(log.records().is_empty());
        for i in 0..FALLBACK_LOG_LEN + 3 {
            log.push(i, Some(ClarabelStatus::MaxIterations), i as u32);
        }
        let r = log.records();
        assert_eq!(r.len(), FALLBACK_LOG_LEN);
        assert_eq!(r[2].pattern, 2);
        assert_eq!(r[3].iterations, 3);
        assert_eq!(r[0].status, Some(ClarabelStatus::MaxIterations));
    }
}
