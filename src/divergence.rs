//! Divergence: the bounds a run must stay inside, and what is reported when it leaves them.
//!
//! Every control step the loop checks, without allocating:
//!
//! * the plant state `x` after each integration: every component finite and `|x_i| ≤
//!   max_state`;
//! * the tracking error at each sample: `‖y − y_d‖₂` finite and `≤ max_output_error`;
//! * the controller's command, and what follows from it (the outputs, the applied efforts, the
//!   force lost to clipping): every component finite;
//! * every estimate (χ, θ, ρ of every compensator): finite. The adaptive laws project the
//!   estimates onto their boxes (`[0, 1]` for χ, `theta_box` and `rho_box` widened to hold 0),
//!   so the only way an estimate leaves its bound is to stop being a number.
//!
//! The first violation stops the run ([`SimError::Diverged`](crate::sim::SimError::Diverged)):
//! the recorders finish with the steps before it (no non-finite number is ever handed to a
//! recorder), and the CLI exits with code 3 after printing the summary with the reason.
//!
//! # Default bounds
//!
//! Both bounds can be set in `[simulation]` (`max_output_error`, `max_state`); by default they
//! are derived from the scenario's own scale (see [`DivergenceBounds::derived`]):
//!
//! * `scale = max(1, Σ_i (|offset_i| + |amplitude_i|) + ‖y(0) − y_d(0)‖₂)` — the size of the
//!   reference plus the initial error, in output units (m, rad), never below 1;
//! * `max_output_error = 100 · scale` — a controller that tracks does not wander a hundred
//!   times the size of the motion it was asked for; the built-in scenarios peak far below
//!   (their largest transient is < 1 % of their bound, see docs/architecture.md);
//! * `max_state = 1e9 · scale` — a blow-up bound, not a physical one: it stops a run that runs
//!   away long before its numbers overflow to infinity, and says which state component went.
//!   The state holds more than the outputs: for the ch. 4 platform an internal coordinate
//!   (q₁ − q₂) that the thesis's scheme does not control drifts by design, past 4·10⁴ within the
//!   first minute of its runs (10⁴ · scale would stop all five of them) and below 10⁶ over
//!   200 s. Set `max_state` for a tighter check of a given plant.

use std::fmt;

/// The bounds a run must stay inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DivergenceBounds {
    /// `‖y − y_d‖₂` at most this (output units)
    pub max_output_error: f64,
    /// every `|x_i|` at most this (state units)
    pub max_state: f64,
}

/// The factor of the scale for the default tracking-error bound.
pub const OUTPUT_ERROR_FACTOR: f64 = 100.0;
/// The factor of the scale for the default state bound.
pub const STATE_FACTOR: f64 = 1e9;

impl DivergenceBounds {
    /// No bound: only non-finite numbers stop a run.
    pub fn unbounded() -> Self {
        Self {
            max_output_error: f64::INFINITY,
            max_state: f64::INFINITY,
        }
    }

    /// The scale of a scenario: `max(1, Σ_i (|offset_i| + |amplitude_i|) + initial_error)`.
    pub fn scale(offset: &[f64], amplitude: &[f64], initial_error: f64) -> f64 {
        let reference: f64 = offset.iter().chain(amplitude).map(|v| v.abs()).sum();
        (reference + initial_error).max(1.0)
    }

    /// The default bounds for a scenario of this scale (module docs).
    pub fn derived(scale: f64) -> Self {
        Self {
            max_output_error: OUTPUT_ERROR_FACTOR * scale,
            max_state: STATE_FACTOR * scale,
        }
    }

    /// The state after an integration: finite, and inside `max_state`.
    #[inline]
    pub fn check_state(&self, t: f64, x: &[f64]) -> Result<(), Divergence> {
        for (i, &v) in x.iter().enumerate() {
            // (`!(a <= b)` is true for NaN too; ±∞ fails the finiteness test even without a bound)
            if !(v.is_finite() && v.abs() <= self.max_state) {
                return Err(Divergence {
                    t,
                    quantity: Quantity::State { index: i },
                    value: v,
                    bound: self.max_state,
                });
            }
        }
        Ok(())
    }

    /// The tracking error norm at a sample: finite, and inside `max_output_error`.
    #[inline]
    pub fn check_output_error(&self, t: f64, error_norm: f64) -> Result<(), Divergence> {
        if error_norm.is_finite() && error_norm <= self.max_output_error {
            Ok(())
        } else {
            Err(Divergence {
                t,
                quantity: Quantity::OutputError,
                value: error_norm,
                bound: self.max_output_error,
            })
        }
    }
}

/// The first number of `values` that is not finite, with its index.
#[inline]
pub fn first_non_finite(values: &[f64]) -> Option<(usize, f64)> {
    values.iter().copied().enumerate().find(|(_, v)| !v.is_finite())
}

/// Which estimate of a compensator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimateKind {
    /// χ, in `[0, 1]`: whether the pattern is the true one (χ* is 1 or 0)
    Chi,
    /// θ, of the unknown plant parameters θ*
    Theta,
    /// ρ, of the failure-signal values ρ*
    Rho,
}

impl EstimateKind {
    /// Its name in keys and messages: `chi`, `theta`, `rho`.
    pub fn name(self) -> &'static str {
        match self {
            EstimateKind::Chi => "chi",
            EstimateKind::Theta => "theta",
            EstimateKind::Rho => "rho",
        }
    }
}

/// What left its bound.
#[derive(Debug, Clone, PartialEq)]
pub enum Quantity {
    /// component `index` (0-based) of the plant state
    State {
        /// which component
        index: usize,
    },
    /// the tracking error norm `‖y − y_d‖₂`
    OutputError,
    /// the controller's command to actuator `actuator` (0-based)
    Command {
        /// which actuator
        actuator: usize,
    },
    /// a number the step derives from the state and the command: `output` (y, per output),
    /// `applied` (what reached each actuator), `force_error` (‖B δ‖, the force lost to
    /// clipping, no index)
    Signal {
        /// `output`, `applied` or `force_error`
        name: &'static str,
        /// the component (0-based); `None` for a scalar
        index: Option<usize>,
    },
    /// an estimate of the compensator of pattern `pattern` (its name); `index` into its
    /// row-major storage (see `PatternView`)
    Estimate {
        /// the pattern's name
        pattern: String,
        /// χ, θ or ρ
        kind: EstimateKind,
        /// position in the estimate's row-major storage
        index: usize,
    },
}

impl Quantity {
    /// A short machine-readable name: `state[3]`, `tracking_error`, `command[2]`,
    /// `estimate.theta[1]` (pattern in [`fmt::Display`]).
    pub fn key(&self) -> String {
        match self {
            Quantity::State { index } => format!("state[{index}]"),
            Quantity::OutputError => "tracking_error".into(),
            Quantity::Command { actuator } => format!("command[{actuator}]"),
            Quantity::Signal { name, index: Some(i) } => format!("{name}[{i}]"),
            Quantity::Signal { name, index: None } => name.to_string(),
            Quantity::Estimate { kind, index, .. } => format!("estimate.{}[{index}]", kind.name()),
        }
    }

    /// The scenario key that bounds it, if one does.
    pub fn bound_key(&self) -> Option<&'static str> {
        match self {
            Quantity::State { .. } => Some("max_state"),
            Quantity::OutputError => Some("max_output_error"),
            _ => None,
        }
    }
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Quantity::State { index } => write!(f, "plant state x[{index}]"),
            Quantity::OutputError => f.write_str("tracking error ‖y − y_d‖"),
            Quantity::Command { actuator } => write!(f, "command to actuator {}", actuator + 1),
            Quantity::Signal {
                name: "output",
                index: Some(i),
            } => write!(f, "output y[{i}]"),
            Quantity::Signal {
                name: "applied",
                index: Some(i),
            } => write!(f, "effort applied to actuator {}", i + 1),
            Quantity::Signal { name: "force_error", .. } => f.write_str("force lost to clipping ‖B δ‖"),
            Quantity::Signal { name, index: Some(i) } => write!(f, "{name}[{i}]"),
            Quantity::Signal { name, index: None } => f.write_str(name),
            Quantity::Estimate { pattern, kind, index } => {
                write!(f, "estimate {}[{index}] of pattern {pattern}", kind.name())
            }
        }
    }
}

/// Why and when a run diverged.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// simulation time of the offending value, s
    pub t: f64,
    /// what left its bound
    pub quantity: Quantity,
    /// the offending value (may be NaN or ±∞)
    pub value: f64,
    /// the bound it exceeded (∞ where only finiteness is required)
    pub bound: f64,
}

impl Divergence {
    /// Whether the value is not a finite number (rather than a finite value past its bound).
    pub fn non_finite(&self) -> bool {
        !self.value.is_finite()
    }
}

/// A number for a message: 6 significant digits, in exponent form outside [1e-3, 1e6).
pub fn short(v: f64) -> String {
    if !v.is_finite() || v == 0.0 {
        return v.to_string();
    }
    if (1e-3..1e6).contains(&v.abs()) {
        let digits = (5 - v.abs().log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.5e}")
    }
}

impl fmt::Display for Divergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "t = {:.3} s: the {} ", self.t, self.quantity)?;
        if self.non_finite() {
            write!(f, "is not finite ({})", self.value)?;
        } else {
            let key = self.quantity.bound_key().unwrap_or("its bound");
            write!(f, "is {}, beyond {key} = {}", short(self.value), short(self.bound))?;
        }
        f.write_str(" (the run diverged)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_catch_nan_infinity_and_values_past_them() {
        let b = DivergenceBounds::derived(2.0);
        assert_eq!(b.max_output_error, 200.0);
        assert_eq!(b.max_state, 2e9);
        let b = DivergenceBounds { max_state: 2e4, ..b };
        assert!(b.check_state(0.0, &[1.0, -2e4, 0.0]).is_ok());
        let d = b.check_state(1.5, &[1.0, f64::NAN, f64::INFINITY]).unwrap_err();
        assert_eq!(d.quantity, Quantity::State { index: 1 });
        assert!(d.non_finite());
        let d = b.check_state(1.5, &[1.0, -2.0001e4]).unwrap_err();
        assert_eq!((d.quantity.clone(), d.value), (Quantity::State { index: 1 }, -2.0001e4));
        assert!(d.to_string().contains("is -20001, beyond max_state = 20000"), "{d}");
        assert!(b.check_output_error(0.0, 200.0).is_ok());
        for bad in [200.5, f64::NAN, f64::INFINITY] {
            let d = b.check_output_error(3.25, bad).unwrap_err();
            assert_eq!(d.quantity, Quantity::OutputError);
            assert!(d.to_string().starts_with("t = 3.250 s: the tracking error"), "{d}");
        }
        let u = DivergenceBounds::unbounded();
        assert!(u.check_state(0.0, &[1e300]).is_ok() && u.check_output_error(0.0, 1e300).is_ok());
        assert!(u.check_output_error(0.0, f64::NAN).is_err() && u.check_state(0.0, &[f64::NEG_INFINITY]).is_err());
    }

    #[test]
    fn short_numbers() {
        assert_eq!(short(220.00000000000003), "220");
        assert_eq!(short(220.04859479597786), "220.049");
        assert_eq!(short(0.0123456789), "0.0123457");
        assert_eq!(short(1.5e7), "1.50000e7");
        assert_eq!(short(-2.5e-5), "-2.50000e-5");
        assert_eq!(short(f64::NAN), "NaN");
    }

    #[test]
    fn the_scale_is_the_reference_plus_the_initial_error_never_below_one() {
        assert_eq!(DivergenceBounds::scale(&[0.0, 0.0], &[0.0, 0.0], 0.0), 1.0);
        assert_eq!(DivergenceBounds::scale(&[2.0, -1.0], &[0.5, 0.0], 0.5), 4.0);
        assert_eq!(first_non_finite(&[1.0, 2.0]), None);
        assert_eq!(first_non_finite(&[1.0, f64::NAN, f64::INFINITY]).map(|p| p.0), Some(1));
    }
}
