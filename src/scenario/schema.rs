//! The scenario file's schema: what `toml` deserializes, before any semantic check. Every
//! table rejects unknown keys; choices deserialize straight into the domain's enums
//! ([`AllocationMode`], [`SolverChoice`], [`QpRows`], [`FixedRuleSpec`], the plants).

use crate::control::bank::{FixedRuleSpec, QpRows};
use crate::control::AllocationMode;
use crate::failures::Basis;
use crate::plants::{HelicopterCh8, HexapodCh5, HexapodParams, ManipulatorCh7, Plant, PlantError, PlatformCh4, PlatformCh6};
use afc_allocation::SolverChoice;
use nalgebra::Matrix3;
use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub description: String,
    pub system: SystemSpec,
    pub controller: ControllerSpec,
    pub bank: BankSpec,
    #[serde(default)]
    pub allocation: AllocationSpec,
    #[serde(default)]
    pub limits: LimitsSpec,
    pub initial: InitialSpec,
    pub reference: ReferenceSpec,
    #[serde(default, rename = "failure")]
    pub failures: Vec<FailureSpec>,
    /// sudden changes of the plant's true parameters (unknown to the controller)
    #[serde(default, rename = "parameter_change")]
    pub parameter_changes: Vec<ParameterChangeSpec>,
    pub simulation: SimulationSpec,
    #[serde(default)]
    pub output: OutputSpec,
    /// the ranges `afc sweep` draws variants from (see [`super::sweep`])
    pub sweep: Option<super::sweep::SweepSpec>,
}

/// `[system]`: the plant and its true parameters (defaults: the thesis's values).
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SystemSpec {
    PlatformCh4(PlatformCh4),
    HexapodCh5(HexapodCh5Spec),
    PlatformCh6(PlatformCh6),
    ManipulatorCh7(ManipulatorCh7Spec),
    HelicopterCh8(HelicopterCh8Spec),
}

impl SystemSpec {
    /// A fresh plant with these parameters; the error names the offending `[system]` key.
    pub fn plant(&self) -> Result<Box<dyn Plant>, PlantError> {
        Ok(match self {
            SystemSpec::PlatformCh4(p) => Box::new(p.clone()),
            SystemSpec::HexapodCh5(h) => Box::new(h.plant()?),
            SystemSpec::PlatformCh6(p) => Box::new(p.clone()),
            SystemSpec::ManipulatorCh7(m) => Box::new(m.plant()?),
            SystemSpec::HelicopterCh8(h) => Box::new(h.plant()?),
        })
    }
}

/// `kind = "manipulator_ch7"`: every key optional (defaults: the thesis's θ and frictions,
/// the layout of `ManipulatorCh7::default`); `link` alone rescales the default base triangle.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManipulatorCh7Spec {
    /// θ₁…θ₉
    pub theta: Option<Vec<f64>>,
    /// viscous friction of the actuated joints
    pub fv: Option<Vec<f64>>,
    /// Coulomb friction of the actuated joints
    pub fc: Option<Vec<f64>>,
    pub link: Option<f64>,
    /// base joints `[[x, y], …]`, one per chain
    pub bases: Option<Vec<[f64; 2]>>,
    /// assembly branch per chain, ±1 (the sign of sin(q_b − q_a))
    pub branch: Option<Vec<f64>>,
    pub coulomb_smoothing: Option<f64>,
    pub singular_sin: Option<f64>,
    /// the parameters the controller does not know, in the controller's θ order
    pub unknown: Option<Vec<String>>,
}

impl ManipulatorCh7Spec {
    fn plant(&self) -> Result<ManipulatorCh7, PlantError> {
        fn fill<const N: usize>(into: &mut [f64; N], from: &Option<Vec<f64>>, key: &str, what: &str) -> Result<(), PlantError> {
            let Some(v) = from else { return Ok(()) };
            if v.len() != N {
                return Err(PlantError::InvalidParameter {
                    name: key.into(),
                    value: v.len() as f64,
                    expected: format!("{N} values ({what}), not {}", v.len()),
                });
            }
            into.copy_from_slice(v);
            Ok(())
        }
        let mut p = ManipulatorCh7::default();
        fill(&mut p.theta, &self.theta, "theta", "theta1..theta9")?;
        fill(&mut p.fv, &self.fv, "fv", "one per actuated joint")?;
        fill(&mut p.fc, &self.fc, "fc", "one per actuated joint")?;
        fill(&mut p.branch, &self.branch, "branch", "+1 or -1 per chain")?;
        if let Some(l) = self.link {
            p.link = l;
            p.bases = ManipulatorCh7::equilateral_bases(std::f64::consts::SQRT_2 * l);
        }
        if let Some(b) = &self.bases {
            if b.len() != 3 {
                return Err(PlantError::InvalidParameter {
                    name: "bases".into(),
                    value: b.len() as f64,
                    expected: "3 base joints [x, y], one per chain".into(),
                });
            }
            p.bases.copy_from_slice(b);
        }
        if let Some(v) = self.coulomb_smoothing {
            p.coulomb_smoothing = v;
        }
        if let Some(v) = self.singular_sin {
            p.singular_sin = v;
        }
        // the plant names θ₃ `theta3`; the file's key is `theta[2]`
        let keyed = |e: PlantError| match e {
            PlantError::InvalidParameter { name, value, expected } => {
                let name = ["theta", "fv", "fc"]
                    .iter()
                    .find_map(|k| {
                        name.strip_prefix(k)
                            .and_then(|i| i.parse::<usize>().ok())
                            .map(|i| format!("{k}[{}]", i - 1))
                    })
                    .unwrap_or(name);
                PlantError::InvalidParameter { name, value, expected }
            }
            other => other,
        };
        p.validate().map_err(keyed)?;
        if let Some(names) = &self.unknown {
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            p.set_unknown(&refs).map_err(|e| PlantError::InvalidParameter {
                name: "unknown".into(),
                value: f64::NAN,
                expected: e.to_string(),
            })?;
        }
        Ok(p)
    }
}

/// `kind = "helicopter_ch8"`: body mass and inertias (the plant's true values, unknown to the
/// controller), the legs' links, and per leg the foot's radial offset and ground height.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HelicopterCh8Spec {
    pub m_c: f64,
    pub i_r: f64,
    pub i_p: f64,
    pub m_link: f64,
    pub i_link: f64,
    pub l_link: f64,
    pub g: f64,
    /// radial distance of each foot outside its hip (6 values)
    pub foot_offset: Option<Vec<f64>>,
    /// ground height under each foot (6 values)
    pub ground: Option<Vec<f64>>,
}

impl Default for HelicopterCh8Spec {
    fn default() -> Self {
        let h = HelicopterCh8::default();
        Self {
            m_c: h.m_c,
            i_r: h.i_r,
            i_p: h.i_p,
            m_link: h.m_link,
            i_link: h.i_link,
            l_link: h.l_link,
            g: h.g,
            foot_offset: None,
            ground: None,
        }
    }
}

impl HelicopterCh8Spec {
    fn plant(&self) -> Result<HelicopterCh8, PlantError> {
        let positive = [
            ("m_c", self.m_c),
            ("i_r", self.i_r),
            ("i_p", self.i_p),
            ("m_link", self.m_link),
            ("i_link", self.i_link),
            ("l_link", self.l_link),
            ("g", self.g),
        ];
        crate::plants::check_positive_parameters(&positive)?;
        let mut p = HelicopterCh8 {
            m_c: self.m_c,
            i_r: self.i_r,
            i_p: self.i_p,
            m_link: self.m_link,
            i_link: self.i_link,
            l_link: self.l_link,
            g: self.g,
            ..HelicopterCh8::default()
        };
        let per_leg = |v: &Option<Vec<f64>>, key: &str, into: &mut [f64; 6], positive: bool| -> Result<(), PlantError> {
            let Some(v) = v else { return Ok(()) };
            if v.len() != 6 {
                return Err(PlantError::InvalidParameter {
                    name: key.into(),
                    value: v.len() as f64,
                    expected: format!("6 values (one per leg), not {}", v.len()),
                });
            }
            for (i, &x) in v.iter().enumerate() {
                if !(x.is_finite() && (!positive || x > 0.0)) {
                    return Err(PlantError::InvalidParameter {
                        name: format!("{key}[{i}]"),
                        value: x,
                        expected: if positive { "a positive finite number" } else { "a finite number" }.into(),
                    });
                }
                into[i] = x;
            }
            Ok(())
        };
        per_leg(&self.foot_offset, "foot_offset", &mut p.foot_offset, true)?;
        per_leg(&self.ground, "ground", &mut p.ground, false)?;
        Ok(p)
    }
}

/// `kind = "hexapod_ch5"`: the geometry as the file gives it (twist in degrees; the pivot
/// height defaults to the one that makes E isotropic).
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HexapodCh5Spec {
    pub m_s: f64,
    pub k: f64,
    pub b: f64,
    pub i_p: [[f64; 3]; 3],
    pub r_base: f64,
    pub r_platform: f64,
    pub height: Option<f64>,
    pub twist_deg: f64,
    pub g: f64,
}

impl Default for HexapodCh5Spec {
    fn default() -> Self {
        let p = HexapodParams::default();
        Self {
            m_s: p.m_s,
            k: p.k,
            b: p.b,
            i_p: [0, 1, 2].map(|r| [0, 1, 2].map(|c| p.i_p[(r, c)])),
            r_base: p.r_base,
            r_platform: p.r_platform,
            height: None,
            twist_deg: p.twist.to_degrees(),
            g: p.g,
        }
    }
}

impl HexapodCh5Spec {
    fn plant(&self) -> Result<HexapodCh5, PlantError> {
        let twist = self.twist_deg.to_radians();
        let invalid_twist = |expected: &str| PlantError::InvalidParameter {
            name: "twist_deg".into(),
            value: self.twist_deg,
            expected: expected.into(),
        };
        if self.height.is_none() && !(HexapodParams::isotropic_height(self.r_base, twist) > 0.0) {
            return Err(invalid_twist(
                "a twist strictly between 0 and 180 degrees (the default height √2·r_base·sin(twist) must be positive; a twist of 0 leaves no strut a moment about z)",
            ));
        }
        let params = HexapodParams {
            m_s: self.m_s,
            k: self.k,
            b: self.b,
            i_p: Matrix3::from_fn(|r, c| self.i_p[r][c]),
            r_base: self.r_base,
            r_platform: self.r_platform,
            height: self.height.unwrap_or_else(|| HexapodParams::isotropic_height(self.r_base, twist)),
            twist,
            g: self.g,
        };
        HexapodCh5::new(params).map_err(|e| match e {
            PlantError::InvalidParameter { name, value, expected } if name == "twist" => PlantError::InvalidParameter {
                name: "twist_deg".into(),
                value: value.to_degrees(),
                expected,
            },
            other => other,
        })
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FamilyName {
    Backstepping,
    SlotineLi,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum ScalarOrList {
    Scalar(f64),
    List(Vec<f64>),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum BoxSpec {
    One([f64; 2]),
    Each(Vec<[f64; 2]>),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    pub family: FamilyName,
    pub c1: Option<f64>,
    pub c2: Option<f64>,
    pub lambda: Option<Vec<f64>>,
    pub kd: Option<Vec<f64>>,
    pub gamma_chi: f64,
    #[serde(default)]
    pub gamma_theta: Option<f64>,
    pub gamma_rho: f64,
    #[serde(default, deserialize_with = "intervals")]
    pub theta_box: Option<Vec<[f64; 2]>>,
    pub theta_init: Option<Vec<f64>>,
    pub chi_init: ScalarOrList,
    #[serde(default)]
    pub rho_init: f64,
    pub basis: Vec<BasisSpec>,
    pub rho_box: BoxSpec,
}

/// A list of `[lower, upper]` intervals, rejecting intervals of another length (the
/// deserializer of `[f64; 2]` would silently drop extra numbers).
fn intervals<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Vec<[f64; 2]>>, D::Error> {
    let list: Vec<Vec<f64>> = Vec::deserialize(d)?;
    let each = list.iter().enumerate().map(|(i, b)| {
        <[f64; 2]>::try_from(b.as_slice()).map_err(|_| {
            serde::de::Error::custom(format!(
                "expected intervals [lower, upper] of 2 numbers; interval {i} has {}",
                b.len()
            ))
        })
    });
    each.collect::<Result<Vec<_>, _>>().map(Some)
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BasisSpec {
    /// (a struct variant, so that `deny_unknown_fields` applies: serde lets unit variants of
    /// an internally tagged enum ignore extra keys)
    Constant {},
    Sinusoid {
        omega: f64,
        #[serde(default)]
        phase: f64,
    },
    Square {
        period: f64,
        #[serde(default)]
        start: f64,
    },
    SquareHigh {
        period: f64,
        #[serde(default)]
        start: f64,
    },
    SquareLow {
        period: f64,
        #[serde(default)]
        start: f64,
    },
}

impl BasisSpec {
    pub fn to_basis(self) -> Basis {
        match self {
            BasisSpec::Constant {} => Basis::Constant,
            BasisSpec::Sinusoid { omega, phase } => Basis::Sinusoid { omega, phase },
            BasisSpec::Square { period, start } => Basis::Square { period, start },
            BasisSpec::SquareHigh { period, start } => Basis::SquareHigh { period, start },
            BasisSpec::SquareLow { period, start } => Basis::SquareLow { period, start },
        }
    }
    pub fn period(&self) -> Option<f64> {
        match *self {
            BasisSpec::Square { period, .. } | BasisSpec::SquareHigh { period, .. } | BasisSpec::SquareLow { period, .. } => Some(period),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BankSpec {
    pub patterns: Option<Vec<Vec<usize>>>,
    pub up_to: Option<usize>,
    pub units: Option<Vec<Vec<usize>>>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AllocationSpec {
    #[serde(default)]
    pub mode: AllocationMode,
    pub fixed: Option<Vec<FixedRuleSpec>>,
    pub weights: Option<Vec<f64>>,
    pub preferred: Option<Vec<f64>>,
    pub slack_weight: Option<f64>,
    #[serde(default)]
    pub solver: SolverChoice,
    /// how a QP compensator forms its command: `solution` (default) or `local_map`
    #[serde(default)]
    pub qp_rows: QpRows,
    /// Clarabel's iteration limit per stage (default `QpSettings::default().max_iterations`)
    pub clarabel_max_iter: Option<u32>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LimitsSpec {
    pub lower: Option<Vec<f64>>,
    pub upper: Option<Vec<f64>>,
    pub rate: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    pub output: Vec<f64>,
    pub output_rate: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    pub offset: Vec<f64>,
    pub amplitude: Option<Vec<f64>>,
    pub omega: Option<Vec<f64>>,
    pub phase: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SignalSpec {
    /// (a struct variant so that unknown keys are rejected, see [`BasisSpec::Constant`])
    Complete {},
    Constant {
        value: f64,
    },
    Sinusoid {
        amplitude: f64,
        omega: f64,
        #[serde(default)]
        phase: f64,
    },
    /// `amplitude · sgn(sin(2π(t − start)/period))`; `start` defaults to the failure's start
    Square {
        amplitude: f64,
        period: f64,
        start: Option<f64>,
    },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureSpec {
    pub actuator: Option<usize>,
    pub unit: Option<usize>,
    pub start: f64,
    pub end: Option<f64>,
    pub signal: SignalSpec,
}

/// `[[parameter_change]]`: at `time`, the plant's true `parameter` becomes `value`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterChangeSpec {
    pub time: f64,
    pub parameter: String,
    pub value: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    pub duration: f64,
    #[serde(default = "default_ts")]
    pub sample_period: f64,
    #[serde(default = "one_usize")]
    pub substeps: usize,
    /// divergence bound on ‖y − y_d‖₂ (output units; default derived from the scenario)
    pub max_output_error: Option<f64>,
    /// divergence bound on every |x_i| of the plant state (default derived from the scenario)
    pub max_state: Option<f64>,
}

fn default_ts() -> f64 {
    1e-3
}
fn one_usize() -> usize {
    1
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    #[serde(default = "default_record_period")]
    pub record_period: f64,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            record_period: default_record_period(),
        }
    }
}

fn default_record_period() -> f64 {
    0.01
}
