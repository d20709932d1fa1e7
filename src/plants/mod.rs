//! Plant models. A plant knows its physics and the structural forms controllers rely on
//! (backstepping form, linear parameterization); it knows nothing of controllers.
//!
//! Every system is `M(q) q̈ + C(q,q̇) q̇ + G(q) = B(q) τ` in some coordinates, with M symmetric
//! positive definite and `Ṁ − 2C` skew-symmetric; the tests check both, and the energy balance
//! `d/dt (T + V) = q̇ᵀ B τ` along simulated trajectories.

pub mod helicopter_ch8;
pub mod hexapod_ch5;
pub mod manipulator_ch7;
pub mod platform_ch4;
pub mod platform_ch6;

use nalgebra::{DMatrix, DVector};

pub use helicopter_ch8::HelicopterCh8;
pub use hexapod_ch5::{HexapodCh5, HexapodParams};
pub use manipulator_ch7::ManipulatorCh7;
pub use platform_ch4::PlatformCh4;
pub use platform_ch6::PlatformCh6;

/// What the simulator needs of a plant. `derivative` must not allocate.
pub trait Plant: Send + Sync {
    /// e.g. "platform_ch6"
    fn name(&self) -> &'static str;
    /// Length of the state vector x.
    fn state_dim(&self) -> usize;
    /// Number of controlled outputs y.
    fn n_outputs(&self) -> usize;
    /// Number of actuators (length of τ).
    fn n_actuators(&self) -> usize;
    /// One name per controlled output, in the order of y (figure and CSV labels).
    fn output_names(&self) -> Vec<String>;
    /// The physical units of the outputs and of the actuators' efforts (figure labels).
    fn physical_units(&self) -> PhysicalUnits;
    /// `ẋ = F(x, τ)` with τ the efforts that reached the plant.
    fn derivative(&self, x: &DVector<f64>, tau: &DVector<f64>, dx: &mut DVector<f64>);
    /// The controlled outputs y(x).
    fn output(&self, x: &DVector<f64>, y: &mut DVector<f64>);
    /// The input matrix the controller sees (B for Lagrangian plants, g₂ for backstepping ones).
    fn input_matrix(&self, x: &DVector<f64>, b: &mut DMatrix<f64>);
    /// Mechanical energy T + V.
    fn energy(&self, x: &DVector<f64>) -> f64;
    /// Power delivered by the actuators, `q̇ᵀ (generalized force of τ)`.
    fn input_power(&self, x: &DVector<f64>, tau: &DVector<f64>) -> f64;
    /// Whether the physical parameters make sense (masses positive, …); the error names the
    /// parameter by its scenario key.
    fn check_parameters(&self) -> Result<(), PlantError> {
        Ok(())
    }
    /// The state with the outputs at `y0` and their rates at `ydot0`.
    fn initial_state(&self, y0: &[f64], ydot0: &[f64]) -> Result<DVector<f64>, PlantError>;
    /// Whether the model is valid at `x` (e.g. a closed chain away from a singular
    /// configuration). The loop calls it after every sample and stops the run on `Err`, before
    /// any non-finite number can appear.
    fn check_state(&self, _x: &DVector<f64>) -> Result<(), PlantError> {
        Ok(())
    }
    /// The true physical parameters a scenario may change during a run (e.g. a payload
    /// dropped at a given time), by name.
    fn parameter_names(&self) -> &'static [&'static str] {
        &[]
    }
    /// Changes a true parameter (see [`Plant::parameter_names`]); the controller is not told.
    fn set_parameter(&mut self, name: &str, _value: f64) -> Result<(), PlantError> {
        Err(PlantError::unknown_parameter(name, self.parameter_names()))
    }
    /// The plant's backstepping form, if it has one (thesis ch. 4–5).
    fn as_backstepping(&self) -> Option<&dyn BacksteppingModel> {
        None
    }
    /// The plant's linearly parameterized Lagrangian form, if it has one (thesis ch. 6–8).
    fn as_lagrangian(&self) -> Option<&dyn LagrangianModel> {
        None
    }
}

/// The physical units of a plant's outputs and of its actuators' efforts, as the figures
/// label their axes (an empty string: no unit shown).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PhysicalUnits {
    /// one per controlled output, in the order of [`Plant::output_names`] (e.g. "m", "rad")
    pub outputs: &'static [&'static str],
    /// the unit of every actuator's effort (e.g. "N", "N·m")
    pub effort: &'static str,
}

/// Why a plant cannot start from, or continue at, a state, or take a parameter value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// the requested initial outputs or rates are impossible for this plant
    #[error("{0}")]
    InvalidInitial(String),
    /// the model is singular or undefined at the current state (e.g. a chain fully stretched)
    #[error("{0}")]
    Singular(String),
    /// a parameter change names a parameter the plant does not have
    #[error("unknown parameter `{name}` (this plant has: {})", if known.is_empty() { "none".to_string() } else { known.join(", ") })]
    UnknownParameter {
        /// the name asked for
        name: String,
        /// the plant's parameter names ([`Plant::parameter_names`])
        known: Vec<String>,
    },
    /// a physical parameter has a value outside its range
    #[error("parameter `{name}` = {value}: {expected}")]
    InvalidParameter {
        /// the parameter's scenario key
        name: String,
        /// the value given
        value: f64,
        /// what the value must be (e.g. "a positive finite number")
        expected: String,
    },
}

impl PlantError {
    /// `name` is not among the `known` parameters.
    pub fn unknown_parameter(name: &str, known: &[&str]) -> Self {
        PlantError::UnknownParameter {
            name: name.to_string(),
            known: known.iter().map(|s| s.to_string()).collect(),
        }
    }
}

/// `Err` naming the first parameter (by its scenario key) that is not a positive finite number.
pub fn check_positive_parameters(params: &[(&str, f64)]) -> Result<(), PlantError> {
    match params.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some(&(name, value)) => Err(PlantError::InvalidParameter {
            name: name.to_string(),
            value,
            expected: "a positive finite number".into(),
        }),
        None => Ok(()),
    }
}

/// The backstepping form of thesis ch. 4–5: `ẋ₁ = f(x₁) x₂`, `ẋ₂ = g₁(x) + g₂(x) u`, `y = x₁`.
pub trait BacksteppingModel: Send + Sync {
    /// Dimension of x₁ (and of x₂): the number of outputs.
    fn n(&self) -> usize;
    /// Number of actuators (length of u).
    fn m(&self) -> usize;
    /// Splits the plant state x into (x₁, x₂).
    fn split(&self, x: &DVector<f64>, x1: &mut DVector<f64>, x2: &mut DVector<f64>);
    /// f(x₁)
    fn f(&self, x1: &DVector<f64>, f: &mut DMatrix<f64>);
    /// f(x₁)⁻¹
    fn f_inv(&self, x1: &DVector<f64>, f_inv: &mut DMatrix<f64>);
    /// d/dt f(x₁)⁻¹ along ẋ₁ = f(x₁) x₂
    fn f_inv_dot(&self, x1: &DVector<f64>, x2: &DVector<f64>, out: &mut DMatrix<f64>);
    /// g₁(x), the drift of ẋ₂
    fn g1(&self, x: &DVector<f64>, g1: &mut DVector<f64>);
    /// g₂(x), the input matrix of ẋ₂ (n × m)
    fn g2(&self, x: &DVector<f64>, g2: &mut DMatrix<f64>);
}

/// A Lagrangian model with linear parameterization (thesis ch. 6–8):
/// `M v̇ + C v + G = Y(q,q̇,v,v̇) θ* + F(q,q̇,v,v̇)`, with θ* unknown to the controller.
pub trait LagrangianModel: Send + Sync {
    /// Number of generalized coordinates q.
    fn n(&self) -> usize;
    /// Number of actuators (length of τ).
    fn m(&self) -> usize;
    /// number of unknown parameters
    fn p(&self) -> usize;
    /// One name per entry of θ*, in its order.
    fn param_names(&self) -> Vec<String>;
    /// Splits the plant state x into (q, q̇).
    fn split(&self, x: &DVector<f64>, q: &mut DVector<f64>, qd: &mut DVector<f64>);
    /// The inertia matrix M(q) (n × n).
    fn mass(&self, q: &DVector<f64>, m: &mut DMatrix<f64>);
    /// The Coriolis/centrifugal matrix C(q, q̇) (n × n), with `Ṁ − 2C` skew-symmetric.
    fn coriolis(&self, q: &DVector<f64>, qd: &DVector<f64>, c: &mut DMatrix<f64>);
    /// The gravity vector G(q).
    fn gravity(&self, q: &DVector<f64>, g: &mut DVector<f64>);
    /// The input matrix B(q) (n × m) mapping actuator efforts to generalized forces.
    fn input(&self, q: &DVector<f64>, b: &mut DMatrix<f64>);
    /// The regressor Y(q, q̇, v, v̇) (n × p) and the known part F(q, q̇, v, v̇), so that
    /// `M v̇ + C v + G = Y θ* + F`.
    fn regressor(
        &self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        v: &DVector<f64>,
        vd: &DVector<f64>,
        y: &mut DMatrix<f64>,
        f: &mut DVector<f64>,
    );
    /// θ*, for tests and reports only — a controller must not read it.
    fn true_params(&self) -> DVector<f64>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_plant_names_a_unit_per_output() {
        let plants: [Box<dyn Plant>; 5] = [
            Box::new(PlatformCh4::default()),
            Box::new(HexapodCh5::default()),
            Box::new(PlatformCh6::default()),
            Box::new(ManipulatorCh7::default()),
            Box::new(HelicopterCh8::default()),
        ];
        for p in &plants {
            let units = p.physical_units();
            assert_eq!(units.outputs.len(), p.n_outputs(), "{}", p.name());
            assert!(units.outputs.iter().chain([&units.effort]).all(|u| !u.is_empty()), "{}", p.name());
        }
    }
}
