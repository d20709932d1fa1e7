//! The two couplings of the QP compensators through the limits on the *total* command: the
//! order in which they allocate, and the rate limit on the total's change.
//!
//! **Order.** The position limits bind the total, so the compensators allocate in turn, each
//! into the room the earlier ones left. The most likely pattern goes first (largest mean χ).
//! Starting from the last step's order, a compensator moves ahead only when its mean χ exceeds
//! its predecessor's by [`ORDER_HYSTERESIS`]: patterns with (nearly) equal χ would otherwise
//! swap places from step to step, and the room each gets — hence the command — would chatter.
//!
//! **Rate.** Rate limits bind the change of the total: once every compensator has allocated,
//! where the total's change `Δ_j = Σ_i (u_ij − u_ij,prev)` exceeds `r_j T_s`, every
//! compensator's change on actuator j is scaled by the same `s_j = r_j T_s / |Δ_j|`. The total
//! then moves by exactly `±r_j T_s` (what the plant's rate limiter would have let through of the
//! unscaled total), and it is a convex combination of the previous total and the new one, both
//! inside the position limits, so it stays inside them too; the plant's limiter never has to
//! act. No compensator is held to a share of the rate budget fixed in advance: the most likely
//! one, which allocates first, may use all of it when the others do not move.

use super::Compensator;
use nalgebra::DVector;

/// How much larger a compensator's mean χ must be than its predecessor's before it takes its
/// place in the allocation order (QP mode).
pub const ORDER_HYSTERESIS: f64 = 0.02;

/// The order in which the QP compensators allocate, most likely pattern first, with
/// [`ORDER_HYSTERESIS`].
pub(super) struct AllocationOrder {
    /// compensator indices, most likely pattern first
    order: Vec<usize>,
    /// mean χ per compensator at this step (scratch)
    mean_chi: Vec<f64>,
}

impl AllocationOrder {
    /// The bank order, for `len` compensators.
    pub(super) fn new(len: usize) -> Self {
        Self {
            order: (0..len).collect(),
            mean_chi: vec![0.0; len],
        }
    }

    /// Moves ahead every compensator whose mean χ exceeds its predecessor's by more than the
    /// hysteresis (insertion from the last step's order) and returns the order.
    pub(super) fn update(&mut self, comps: &[Compensator]) -> &[usize] {
        for (m, c) in self.mean_chi.iter_mut().zip(comps.iter()) {
            // (nalgebra's `mean`, summed in the same order, without its strided iterator)
            let chi = c.chi.as_slice();
            *m = if chi.is_empty() {
                0.0
            } else {
                chi.iter().fold(0.0, |a, &x| a + x) / chi.len() as f64
            };
        }
        for i in 1..self.order.len() {
            let mut k = i;
            while k > 0 && self.mean_chi[self.order[k]] > self.mean_chi[self.order[k - 1]] + ORDER_HYSTERESIS {
                self.order.swap(k, k - 1);
                k -= 1;
            }
        }
        &self.order
    }
}

/// The rate limit on the total command, shared by the compensators (see the module docs).
pub(super) struct TotalRateLimit {
    /// r_j (m; ∞ for none)
    rate: DVector<f64>,
    /// each compensator's command at the previous step
    last_command: Vec<DVector<f64>>,
    /// no step has been commanded yet: there is no previous command to limit the change from
    first_step: bool,
    /// the total command's change and its scale per actuator (m; scratch)
    change: Vec<f64>,
    scale: Vec<f64>,
}

impl TotalRateLimit {
    /// The limit for rate limits `rate` (m; ∞ for none) and compensators with `healthy`
    /// rows each; `None` when no rate limit is finite.
    pub(super) fn new(rate: &[f64], healthy: impl Iterator<Item = usize>) -> Option<Self> {
        rate.iter().any(|r| r.is_finite()).then(|| Self {
            rate: DVector::from_column_slice(rate),
            last_command: healthy.map(DVector::zeros).collect(),
            first_step: true,
            change: vec![0.0; rate.len()],
            scale: vec![1.0; rate.len()],
        })
    }

    /// Keeps the total command's change inside the rate box by scaling every compensator's
    /// change on an actuator by the same factor; the scaled commands become the compensators'
    /// previous commands. (The first step has no previous command: nothing is scaled.)
    pub(super) fn apply(&mut self, comps: &mut [Compensator], sample_period: f64) {
        if !self.first_step {
            let change = self.change.as_mut_slice();
            change.fill(0.0);
            for (c, last) in comps.iter().zip(&self.last_command) {
                for ((&j, &u), &last) in c.pattern.healthy.iter().zip(c.command.as_slice()).zip(last.as_slice()) {
                    change[j] += u - last;
                }
            }
            let scale = self.scale.as_mut_slice();
            let mut any = false;
            for ((s, &d), &r) in scale.iter_mut().zip(change.iter()).zip(self.rate.as_slice()) {
                let budget = r * sample_period;
                *s = if d.abs() > budget { budget / d.abs() } else { 1.0 };
                any |= *s < 1.0;
            }
            if any {
                for (c, last) in comps.iter_mut().zip(&self.last_command) {
                    for ((&j, u), &last) in c.pattern.healthy.iter().zip(c.command.as_mut_slice()).zip(last.as_slice()) {
                        if scale[j] < 1.0 {
                            *u = last + scale[j] * (*u - last);
                        }
                    }
                }
            }
        }
        for (c, last) in comps.iter().zip(self.last_command.iter_mut()) {
            last.copy_from(&c.command);
        }
        self.first_step = false;
    }
}
