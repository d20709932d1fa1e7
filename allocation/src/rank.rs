//! The rank rule shared by every factorization of the crate.
//!
//! A factorization calls a matrix rank deficient when a pivot is at or below `RANK_TOL` times
//! the largest diagonal entry (Cholesky) or the largest entry (LU). Every user of a free set's
//! Gram matrix — the exact evaluation, the fixed `pinv` map, the active-set solver's
//! linear-dependence test, the dynamic-size kernels — takes the threshold from here, so they
//! all make the same decision on the same data.

/// A pivot below `RANK_TOL` times the largest diagonal entry counts as zero (rank deficiency).
pub(crate) const RANK_TOL: f64 = 1e-10;
