//! Actuator failures: basis functions, failure signals, events, units and the failure schedule.
//!
//! A failed actuator j outputs `τ̄_j(t) = ρ_j*ᵀ f_aj(t)` (thesis eqs. 4.3, 6.3): known basis
//! functions `f_aj` with unknown values `ρ_j*`. The same [`Basis`] type describes both the true
//! failure signal (with its values) and the controller's model of it (the basis it adapts over).
//!
//! Square waves use `sgn(sin(2π(t − t₀)/T))` with the convention `sgn(0) = +1`, so a square
//! wave is high on `[t₀ + kT, t₀ + (k+½)T)` and low on the other half period (thesis eq. 6.60).
//! The one-sided bases of thesis eq. 6.61 are `(sgn(·) + 1)/2 ∈ {0, 1}` (high half) and
//! `(sgn(·) − 1)/2 ∈ {−1, 0}` (low half). All three are 0 before `t₀`: the failure model holds
//! for `t ≥ t_f` only, and a basis that is zero before the failure cannot disturb the loop.

/// A known basis function of time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Basis {
    /// `1` (lock-in-place)
    Constant,
    /// `sin(ω t + φ)`
    Sinusoid {
        /// ω, rad/s
        omega: f64,
        /// φ, rad
        phase: f64,
    },
    /// `sgn(sin(2π(t − start)/period))`
    Square {
        /// T, s
        period: f64,
        /// t₀, s (the wave is 0 before it)
        start: f64,
    },
    /// `(sgn(sin(2π(t − start)/period)) + 1)/2` — thesis eq. 6.61, `f_a1`
    SquareHigh {
        /// T, s
        period: f64,
        /// t₀, s (the wave is 0 before it)
        start: f64,
    },
    /// `(sgn(sin(2π(t − start)/period)) − 1)/2` — thesis eq. 6.61, `f_a2`
    SquareLow {
        /// T, s
        period: f64,
        /// t₀, s (the wave is 0 before it)
        start: f64,
    },
}

fn square_sign(t: f64, period: f64, start: f64) -> f64 {
    let phase = ((t - start) / period).rem_euclid(1.0);
    if phase < 0.5 {
        1.0
    } else {
        -1.0
    }
}

impl Basis {
    /// The basis function's value at time `t` (s).
    pub fn eval(&self, t: f64) -> f64 {
        match *self {
            Basis::Constant => 1.0,
            Basis::Sinusoid { omega, phase } => (omega * t + phase).sin(),
            Basis::Square { start, .. } | Basis::SquareHigh { start, .. } | Basis::SquareLow { start, .. } if t < start => 0.0,
            Basis::Square { period, start } => square_sign(t, period, start),
            Basis::SquareHigh { period, start } => (square_sign(t, period, start) + 1.0) / 2.0,
            Basis::SquareLow { period, start } => (square_sign(t, period, start) - 1.0) / 2.0,
        }
    }
}

/// What a failed actuator outputs: `Σ_k value_k · basis_k(t)`. A complete failure has no terms.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureSignal {
    /// `(basis_k, value_k)`, values in actuator units (N or N·m)
    pub terms: Vec<(Basis, f64)>,
}

impl FailureSignal {
    /// A complete failure: the actuator outputs 0.
    pub fn complete() -> Self {
        Self { terms: Vec::new() }
    }
    /// The failed actuator's output at time `t` (s), in actuator units.
    pub fn eval(&self, t: f64) -> f64 {
        self.terms.iter().map(|(b, v)| v * b.eval(t)).sum()
    }
}

/// Actuators that fail together (thesis ch. 8: both joints of a leg). By default every
/// actuator is its own unit.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureUnits {
    units: Vec<Vec<usize>>,
}

impl FailureUnits {
    /// Every one of the `m` actuators its own unit.
    pub fn singletons(m: usize) -> Self {
        Self {
            units: (0..m).map(|j| vec![j]).collect(),
        }
    }
    /// Groups must partition `0..m`; the caller validates (see the scenario loader).
    pub fn new(units: Vec<Vec<usize>>) -> Self {
        Self { units }
    }
    /// The number of units.
    pub fn len(&self) -> usize {
        self.units.len()
    }
    /// Whether there are no units.
    pub fn is_empty(&self) -> bool {
        self.units.is_empty()
    }
    /// The actuators (0-based) of unit `unit` (0-based).
    pub fn actuators(&self, unit: usize) -> &[usize] {
        &self.units[unit]
    }
}

/// One failure: `unit` fails at `start` with `signal` on each of its actuators, and recovers
/// at `end` if given.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureEvent {
    /// the failing unit (0-based index into [`FailureUnits`])
    pub unit: usize,
    /// failure time, s
    pub start: f64,
    /// recovery time, s; `None`: failed to the end of the run
    pub end: Option<f64>,
    /// what each of the unit's actuators outputs while failed
    pub signal: FailureSignal,
}

impl FailureEvent {
    /// Whether the unit is failed at time `t` (s): `start ≤ t < end`.
    pub fn active(&self, t: f64) -> bool {
        t >= self.start && self.end.is_none_or(|e| t < e)
    }
    /// Whether both events fail the same unit at some common time.
    pub fn overlaps(&self, other: &FailureEvent) -> bool {
        let end = |e: &FailureEvent| e.end.unwrap_or(f64::INFINITY);
        self.unit == other.unit && self.start < end(other) && other.start < end(self)
    }
}

/// The true failure history of a run (unknown to the controller).
#[derive(Debug, Clone, PartialEq)]
pub struct FailureSchedule {
    /// the actuators that fail together
    pub units: FailureUnits,
    /// the failures of the run
    pub events: Vec<FailureEvent>,
}

impl FailureSchedule {
    /// Writes σ (failed flags) and τ̄ (failure values) at time t. Later events win where
    /// events overlap on an actuator (the loader rejects overlaps).
    pub fn state_at(&self, t: f64, failed: &mut [bool], value: &mut [f64]) {
        failed.iter_mut().for_each(|f| *f = false);
        value.iter_mut().for_each(|v| *v = 0.0);
        for ev in &self.events {
            if ev.active(t) {
                let v = ev.signal.eval(t);
                for &j in self.units.actuators(ev.unit) {
                    failed[j] = true;
                    value[j] = v;
                }
            }
        }
    }

    /// Sorted, de-duplicated times at which the failure state changes (segment boundaries).
    pub fn event_times(&self, duration: f64) -> Vec<f64> {
        let mut times: Vec<f64> = self
            .events
            .iter()
            .flat_map(|e| std::iter::once(e.start).chain(e.end))
            .filter(|&t| t > 0.0 && t < duration)
            .collect();
        times.sort_by(|a, b| a.total_cmp(b));
        times.dedup();
        times
    }
}
