//! The crate's error type: what was wrong with the input, or that Clarabel could not be set up.
//! A solver that runs but does not converge is not an error — its status is data in the
//! solution, and a counted fallback answers.

/// Errors of the allocation crate. Every variant says what was wrong with the input.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum AllocError {
    /// An input has the wrong size.
    #[error("dimension mismatch: {what}: expected {expected}, got {got}")]
    Dimension {
        /// which input
        what: &'static str,
        /// the size the allocator needs
        expected: usize,
        /// the size it was given
        got: usize,
    },
    /// An input has the right size but a value the problem cannot take.
    #[error("invalid {what}: {why}")]
    Invalid {
        /// which input
        what: &'static str,
        /// what is wrong with it
        why: String,
    },
    /// A fixed rule's effective matrix `B H` lacks rank `n`.
    #[error("the effective matrix B·H is rank deficient (rank < {n}): the rule cannot deliver every force")]
    RankDeficient {
        /// the number of forces the rule must deliver
        n: usize,
    },
    /// Clarabel rejected the problem or its settings at construction.
    #[error("clarabel setup failed: {0}")]
    Solver(String),
}
