//! The 2-DOF redundantly actuated parallel manipulator of thesis ch. 7 (eqs. 7.1–7.9, 7.41–7.42),
//! in task space `q_o = (x, y)`, with the inertia parameters θ₁…θ₉ (any subset) unknown to the
//! controller.
//!
//! # Geometry
//!
//! Three planar chains i = 1, 2, 3 move in a horizontal plane (no gravity). Chain i has an
//! actuated joint at its base `A_i = (x_ai, y_ai)` and a passive joint at its elbow; both links
//! have length l, and the tips of the three distal links meet at the end-effector joint O. The
//! joint angles are **absolute** (measured from the x axis, as in the thesis's eqs. 7.5 and 7.42:
//! `cos(q_ai − q_bi)` couples the two links of a chain):
//!
//! ```text
//!   O = A_i + l (cos q_ai, sin q_ai) + l (cos q_bi, sin q_bi),        i = 1, 2, 3
//!   q = (q_a1, q_a2, q_a3, q_b1, q_b2, q_b3)                           (thesis ordering)
//! ```
//!
//! **Inverse kinematics on a fixed assembly branch.** With `d_i = O − A_i`, `ρ_i = |d_i|`,
//! `φ_i = atan2(d_i)` and `γ_i = q_bi − q_ai ∈ (−π, π)`, the chain is an isosceles triangle:
//!
//! ```text
//!   cos γ_i = (ρ_i² − 2l²) / (2l²),   γ_i = σ_i acos(cos γ_i),   q_ai = φ_i − γ_i/2,   q_bi = φ_i + γ_i/2
//! ```
//!
//! `σ_i = ±1` is the chain's assembly branch (the sign of `sin γ_i`, a scenario key): σ = +1 puts
//! the elbow to the right of the line from A_i to O. The two branches meet only where
//! `sin γ_i = 0` — the chain fully stretched (`ρ_i = 2l`) or folded back (`ρ_i = 0`) — so a
//! continuous motion cannot leave its branch without passing a configuration where
//! `|sin γ_i|` falls below the threshold `singular_sin`, and [`Plant::check_state`] stops the run
//! there (naming the chain, `sin γ_i` and `ρ_i`), before anything is singular.
//!
//! **The state** is `x = (x, y, ẋ, ẏ)`; the joint angles are functions of (x, y) by the inverse
//! kinematics above, so the chains close exactly at every instant (no constraint drift by
//! construction; the test suite integrates the joint angles independently with `q̇ = E q̇_o` and
//! reports the drift of that integration against this closure).
//!
//! # Velocity map E (thesis §7.4.1)
//!
//! Differentiating the tip position of chain i, `ȯ = l(−sin q_a, cos q_a) q̇_a + l(−sin q_b, cos q_b) q̇_b`,
//! and inverting the 2×2 chain Jacobian (determinant `l² sin γ_i`):
//!
//! ```text
//!   q̇_ai =  r_i (cos q_bi ẋ + sin q_bi ẏ),   q̇_bi = −r_i (cos q_ai ẋ + sin q_ai ẏ),   r_i = 1 / (l sin(q_bi − q_ai))
//! ```
//!
//! so `q̇ = E q̇_o` with E (6×2) as printed in the thesis, and J (3×2) its first three rows (the
//! actuated joints): `q̇_a = J q̇_o`. E spans the null space of the constraint Jacobian
//! `A = ∂H/∂q` of the closure `H(q) = (O₁ − O₂, O₁ − O₃) = 0` (eq. 7.5, whose printed entries have
//! typos), hence `A E = 0` and `Eᵀ Aᵀ = 0`: premultiplying the constrained joint-space dynamics
//! by Eᵀ removes the constraint forces `Aᵀλ`. Since τ and f vanish on the passive joints,
//! `Eᵀ τ = Jᵀ τ_a` and `Eᵀ f = Jᵀ f_a`. Row by row, with `Ė` along the motion (`ṙ_i = −r_i cot γ_i γ̇_i`):
//!
//! ```text
//!   E_i = r_i [ cos q_b   sin q_b ]     Ė_i = ṙ_i/r_i E_i + r_i [ −sin q_b q̇_b    cos q_b q̇_b ]
//!             [ −cos q_a −sin q_a ]                             [  sin q_a q̇_a   −cos q_a q̇_a ]
//! ```
//!
//! # Dynamics
//!
//! Chain i (link a from A_i, link b from the elbow, absolute angles) has kinetic energy
//! `T_i = ½ θ_a q̇_a² + θ_ab cos(q_a − q_b) q̇_a q̇_b + ½ θ_b q̇_b²`, where for link masses m,
//! centres of mass at distances l_c from the proximal joints and central inertias I,
//!
//! ```text
//!   θ_a = I_a + m_a l_ca² + m_b l²   (θ₁, θ₂, θ₃)      θ_b = I_b + m_b l_cb²   (θ₄, θ₅, θ₆)
//!   θ_ab = m_b l l_cb                (θ₇, θ₈, θ₉)
//! ```
//!
//! The Euler–Lagrange equations give the chain's `D_i q̈_i + C_i q̇_i = τ_i − f_i` with
//!
//! ```text
//!   D_i = [ θ_a                θ_ab cos(q_a − q_b) ]     C_i = [  0                          θ_ab sin(q_a − q_b) q̇_b ]
//!         [ θ_ab cos(q_a − q_b)  θ_b               ]           [ −θ_ab sin(q_a − q_b) q̇_a    0                      ]
//! ```
//!
//! (thesis eq. 7.42, whose printed `C_c` repeats a row), `Ḋ_i − 2C_i = θ_ab sin(q_a − q_b)(q̇_a + q̇_b) [[0, −1], [1, 0]]`
//! skew-symmetric. `D_c`, `C_c` (6×6) are these blocks in the thesis's joint ordering. In task
//! space (eq. 7.9, with `q̈ = E q̈_o + Ė q̇_o`):
//!
//! ```text
//!   M(q_o) q̈_o + C(q_o, q̇_o) q̇_o + Jᵀ f_a(q̇_a) = Jᵀ τ_a
//!   M = Eᵀ D_c E = Σ_i E_iᵀ D_i E_i,      C = Eᵀ (D_c Ė + C_c E) = Σ_i E_iᵀ (D_i Ė_i + C_i E_i)
//! ```
//!
//! M is symmetric positive definite wherever every chain is regular (D_c is SPD when
//! `θ_a θ_b > θ_ab²`, and E has full column rank because each E_i is invertible), and
//! `Ṁ − 2C = (ĖᵀD_cE − EᵀD_cĖ) + Eᵀ(Ḋ_c − 2C_c)E` is skew-symmetric. With `T = ½ q̇_oᵀ M q̇_o` and no
//! potential energy, `dT/dt = q̇_aᵀ τ_a − q̇_aᵀ f_a`: friction is the only loss.
//!
//! **Friction** on the actuated joints (eq. 7.2): `f_ai = f_ci sgn(q̇_ai) + f_vi q̇_ai`. The sign
//! is replaced by `tanh(q̇_ai / ε)` (ε = `coulomb_smoothing`, default 0.01 rad/s): RK4 loses its
//! order on a discontinuous right-hand side, and the smooth law still dissipates
//! (`q̇ tanh(q̇/ε) ≥ 0`). The plant and the controller's known model use the same law. The
//! smoothing acts like a viscous coefficient `f_c/ε` near rest; with ε = 0.01 rad/s and
//! T_s = 1 ms it stays inside RK4's stability region on this robot (checked by the model tests).
//!
//! # Linear parameterization
//!
//! All of `π = (θ₁…θ₉, f_v1, f_v2, f_v3, f_c1, f_c2, f_c3)` enters linearly. With `u = E v`,
//! `u̇ = E v̇ + Ė v` (joint-space images of the Slotine–Li signals), `q̇ = E q̇_o`, and `e_ai`, `e_bi`
//! the rows of E of chain i (as column vectors), `c_i = cos(q_ai − q_bi)`, `s_i = sin(q_ai − q_bi)`:
//!
//! ```text
//!   M v̇ + C v + Jᵀ f_a = Σ_k Y_k π_k
//!   Y_{θa,i}  = e_ai u̇_ai
//!   Y_{θb,i}  = e_bi u̇_bi
//!   Y_{θab,i} = c_i (e_ai u̇_bi + e_bi u̇_ai) + s_i (e_ai q̇_bi u_bi − e_bi q̇_ai u_ai)
//!   Y_{fv,i}  = e_ai q̇_ai,        Y_{fc,i} = e_ai tanh(q̇_ai / ε)
//! ```
//!
//! The controller's unknown parameters are a chosen subset of π (`[system] unknown`, by name:
//! `theta1`…`theta9`, `fv1`…`fv3`, `fc1`…`fc3`; the thesis's run has θ₁ and θ₂ unknown): their
//! columns form Y, and the known ones are summed into F, so `M v̇ + C v + G + Jᵀ f_a = Y θ* + F`
//! with G = 0. Friction therefore lives in F (or Y), not in [`LagrangianModel::gravity`].
//!
//! # Choices where the thesis is silent or inconsistent
//!
//! * **Link length and base layout.** The thesis gives neither. The θ's fix `m_b l²` only
//!   within `θ_ab²/θ_b ≤ m_b l² ≤ θ_a` (from `I_b ≥ 0`, `I_a + m_a l_ca² ≥ 0`), i.e. chain 1:
//!   0.048–0.093 kg·m², chains 2, 3: 0.015–0.043 kg·m². With l = 0.25 m and `l_cb = l/2` these are
//!   distal links of 1.36 kg (chain 1, which the values suggest carries the end effector) and
//!   0.36 kg, `I_b` = 0.0168 and 0.0030 kg·m², proximal parts `I_a + m_a l_ca²` = 0.0080 and
//!   0.0205 kg·m² — a bench-top robot. The thesis's initial point (0.3, 0.3) and reference
//!   (2.2, 2.9) are 3.22 apart, so every chain reaching both needs `4l ≥ 3.22`, l ≥ 0.8 m, and
//!   `m_b l² ≤ θ_a` then allows distal links of at most 0.14 kg (chain 1) and 0.07 kg (chains 2,
//!   3) for 0.8 m — not a physical match for these θ's. Bases on an equilateral triangle of
//!   circumradius `R = √2 l` about the origin, A₁ at 210°, A₂ at 330°, A₃ at 90°: at the centre each
//!   chain has `γ = 90°` (`sin γ = 1`, best conditioned), and with σ = +1 for all chains the
//!   three distal links point 120° apart (J isotropic, every pair of actuators spans the plane).
//! * **Reference and initial point.** The thesis's points mapped into this workspace by
//!   `p ↦ 0.03 (p − (1.25, 1.6))` m: initial `(−0.0285, −0.039)`, reference `(0.0285, 0.039)`,
//!   both 0.048 m from the centre, where every chain has `|sin γ| ≥ 0.96` and every pair of
//!   distal links is at least 41° apart.
//! * Friction smoothing as above; the thesis's C_c row repetition and the typos of eq. 7.5 are
//!   not carried over.

use super::{LagrangianModel, PhysicalUnits, Plant, PlantError};
use nalgebra::{DMatrix, DVector, Matrix2, SMatrix, SVector, Vector2};

/// Number of physical parameters π = (θ₁…θ₉, f_v1…f_v3, f_c1…f_c3).
pub const N_PARAMS: usize = 15;

/// Names of π's components, as used by `[system] unknown` and [`Plant::set_parameter`].
pub const PARAM_NAMES: [&str; N_PARAMS] = [
    "theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta7", "theta8", "theta9", "fv1", "fv2", "fv3", "fc1", "fc2", "fc3",
];

/// Below this, `sin γ` is floored (sign kept) inside `derivative` and the model functions, so a
/// state past a singularity (only ever reached inside an RK4 stage, since `check_state` stops the
/// run first) gives large but finite numbers, never NaN.
const SIN_FLOOR: f64 = 1e-6;

/// One chain's joint angles from the inverse kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain {
    /// actuated (base) joint angle, absolute
    pub qa: f64,
    /// passive (elbow) joint angle, absolute
    pub qb: f64,
    /// sin(q_b − q_a), floored at ±SIN_FLOOR (sign = branch)
    pub sin_g: f64,
    /// cos(q_b − q_a), clamped to [−1, 1]
    pub cos_g: f64,
    /// |O − A_i|
    pub dist: f64,
    /// the unfloored |sin(q_b − q_a)| (0 when O is out of reach)
    pub sin_abs: f64,
}

/// The manipulator of thesis ch. 7: its true parameters, its geometry, and which of the
/// parameters the controller estimates.
#[derive(Debug, Clone, PartialEq)]
pub struct ManipulatorCh7 {
    /// θ₁…θ₉ (kg·m²)
    pub theta: [f64; 9],
    /// viscous friction of the actuated joints (N·m·s/rad)
    pub fv: [f64; 3],
    /// Coulomb friction of the actuated joints (N·m)
    pub fc: [f64; 3],
    /// link length l (m), all six links
    pub link: f64,
    /// base joints A₁, A₂, A₃ (m)
    pub bases: [[f64; 2]; 3],
    /// assembly branch σ_i = sign of sin(q_bi − q_ai), ±1
    pub branch: [f64; 3],
    /// ε of `tanh(q̇/ε)` in the Coulomb term (rad/s)
    pub coulomb_smoothing: f64,
    /// `check_state` fails when some |sin(q_bi − q_ai)| is below this
    pub singular_sin: f64,
    /// indices into π of the parameters unknown to the controller
    unknown: Vec<usize>,
}

impl Default for ManipulatorCh7 {
    /// Thesis §7.4.2 values, θ₁ and θ₂ unknown; geometry as in the module doc.
    fn default() -> Self {
        Self {
            theta: [0.0932, 0.0427, 0.0427, 0.0381, 0.0085, 0.0085, 0.0426, 0.0111, 0.0111],
            fv: [2.9936, 2.7617, 2.8771],
            fc: [0.4976, 0.4570, 0.3006],
            link: 0.25,
            bases: Self::equilateral_bases(0.25 * std::f64::consts::SQRT_2),
            branch: [1.0; 3],
            coulomb_smoothing: 0.01,
            singular_sin: 0.05,
            unknown: vec![0, 1],
        }
    }
}

/// Smooth sign used for the Coulomb term.
#[inline]
pub fn smooth_sign(w: f64, eps: f64) -> f64 {
    (w / eps).tanh()
}

impl ManipulatorCh7 {
    /// A₁ at 210°, A₂ at 330°, A₃ at 90° on a circle of the given radius about the origin.
    pub fn equilateral_bases(radius: f64) -> [[f64; 2]; 3] {
        let at = |deg: f64| {
            let a = deg.to_radians();
            [radius * a.cos(), radius * a.sin()]
        };
        [at(210.0), at(330.0), at(90.0)]
    }

    /// Resolves parameter names (`theta1`…, `fv1`…, `fc1`…) to indices into π.
    pub fn param_index(name: &str) -> Option<usize> {
        PARAM_NAMES.iter().position(|n| *n == name)
    }

    /// Chooses which parameters the controller does not know (names of [`PARAM_NAMES`], no
    /// repeats; order kept: it is the order of θ in the controller).
    pub fn set_unknown(&mut self, names: &[&str]) -> Result<(), PlantError> {
        let mut idx = Vec::with_capacity(names.len());
        for n in names {
            let i = Self::param_index(n).ok_or_else(|| PlantError::UnknownParameter {
                name: n.to_string(),
                known: PARAM_NAMES.iter().map(|s| s.to_string()).collect(),
            })?;
            if idx.contains(&i) {
                return Err(PlantError::InvalidParameter {
                    name: n.to_string(),
                    value: f64::NAN,
                    expected: "each unknown parameter listed once".into(),
                });
            }
            idx.push(i);
        }
        self.unknown = idx;
        Ok(())
    }

    /// The indices into π of the parameters unknown to the controller, in the order of its θ.
    pub fn unknown(&self) -> &[usize] {
        &self.unknown
    }

    /// π = (θ₁…θ₉, f_v, f_c).
    pub fn params(&self) -> SVector<f64, N_PARAMS> {
        let mut p = SVector::<f64, N_PARAMS>::zeros();
        for k in 0..9 {
            p[k] = self.theta[k];
        }
        for i in 0..3 {
            p[9 + i] = self.fv[i];
            p[12 + i] = self.fc[i];
        }
        p
    }

    /// Checks the physical consistency of the parameters and the geometry.
    pub fn validate(&self) -> Result<(), PlantError> {
        for k in 0..N_PARAMS {
            self.check_value(k, self.params()[k])?;
        }
        for i in 0..3 {
            let (a, b, ab) = (self.theta[i], self.theta[3 + i], self.theta[6 + i]);
            if !(a * b > ab * ab) {
                return Err(PlantError::InvalidParameter {
                    name: PARAM_NAMES[6 + i].into(),
                    value: ab,
                    expected: format!(
                        "chain {} inertia positive definite: theta{}·theta{} = {} > theta{}² (= {})",
                        i + 1,
                        i + 1,
                        i + 4,
                        a * b,
                        i + 7,
                        ab * ab
                    ),
                });
            }
        }
        let checks = [
            ("link", self.link, self.link > 0.0),
            ("coulomb_smoothing", self.coulomb_smoothing, self.coulomb_smoothing > 0.0),
            (
                "singular_sin",
                self.singular_sin,
                self.singular_sin > 0.0 && self.singular_sin < 1.0,
            ),
        ];
        for (name, value, ok) in checks {
            if !(ok && value.is_finite()) {
                return Err(PlantError::InvalidParameter {
                    name: name.into(),
                    value,
                    expected: if name == "singular_sin" {
                        "a value in (0, 1)".into()
                    } else {
                        "a positive value".into()
                    },
                });
            }
        }
        for (i, s) in self.branch.iter().enumerate() {
            if *s != 1.0 && *s != -1.0 {
                return Err(PlantError::InvalidParameter {
                    name: format!("branch[{i}]"),
                    value: *s,
                    expected: "+1 or −1".into(),
                });
            }
        }
        Ok(())
    }

    fn check_value(&self, k: usize, v: f64) -> Result<(), PlantError> {
        // θ₁…θ₆ are inertias (> 0); θ₇…θ₉ = m_b l l_cb and the frictions are ≥ 0.
        let ok = v.is_finite() && if k < 6 { v > 0.0 } else { v >= 0.0 };
        if ok {
            Ok(())
        } else {
            Err(PlantError::InvalidParameter {
                name: PARAM_NAMES[k].into(),
                value: v,
                expected: if k < 6 {
                    "a positive inertia".into()
                } else {
                    "a non-negative value".into()
                },
            })
        }
    }

    /// Inverse kinematics of the three chains on their branches (guarded: never NaN).
    pub fn chains(&self, x: f64, y: f64) -> [Chain; 3] {
        let l = self.link;
        let mut out = [Chain {
            qa: 0.0,
            qb: 0.0,
            sin_g: SIN_FLOOR,
            cos_g: 1.0,
            dist: 0.0,
            sin_abs: 0.0,
        }; 3];
        for i in 0..3 {
            let (dx, dy) = (x - self.bases[i][0], y - self.bases[i][1]);
            let dist = dx.hypot(dy);
            let phi = dy.atan2(dx);
            let c = ((dist * dist - 2.0 * l * l) / (2.0 * l * l)).clamp(-1.0, 1.0);
            let s_abs = (1.0 - c * c).max(0.0).sqrt();
            let g = self.branch[i] * c.acos();
            out[i] = Chain {
                qa: phi - 0.5 * g,
                qb: phi + 0.5 * g,
                sin_g: self.branch[i] * s_abs.max(SIN_FLOOR),
                cos_g: c,
                dist,
                sin_abs: if dist < 2.0 * l { s_abs } else { 0.0 },
            };
        }
        out
    }

    /// The six joint angles (q_a1, q_a2, q_a3, q_b1, q_b2, q_b3) at the end-effector position.
    pub fn joint_angles(&self, x: f64, y: f64) -> [f64; 6] {
        let ch = self.chains(x, y);
        [ch[0].qa, ch[1].qa, ch[2].qa, ch[0].qb, ch[1].qb, ch[2].qb]
    }

    /// Chain closure `H(q) = (O₁ − O₂, O₁ − O₃)` (eq. 7.5 corrected), O_i the tip of chain i.
    pub fn closure(&self, q: &[f64; 6]) -> [f64; 4] {
        let o = |i: usize| self.tip(i, q[i], q[3 + i]);
        let (o1, o2, o3) = (o(0), o(1), o(2));
        [o1[0] - o2[0], o1[1] - o2[1], o1[0] - o3[0], o1[1] - o3[1]]
    }

    /// Tip of chain i for joint angles (q_a, q_b).
    pub fn tip(&self, i: usize, qa: f64, qb: f64) -> [f64; 2] {
        let l = self.link;
        [
            self.bases[i][0] + l * (qa.cos() + qb.cos()),
            self.bases[i][1] + l * (qa.sin() + qb.sin()),
        ]
    }

    /// Constraint Jacobian `A = ∂H/∂q` (4×6, thesis eq. 7.6 corrected).
    pub fn constraint_jacobian(&self, q: &[f64; 6]) -> SMatrix<f64, 4, 6> {
        let l = self.link;
        let mut a = SMatrix::<f64, 4, 6>::zeros();
        // ∂O_i/∂q_ai = l(−sin q_ai, cos q_ai), ∂O_i/∂q_bi = l(−sin q_bi, cos q_bi)
        let d = |ang: f64| [-l * ang.sin(), l * ang.cos()];
        for (row, other) in [(0usize, 1usize), (2, 2)] {
            for k in 0..2 {
                a[(row + k, 0)] = d(q[0])[k];
                a[(row + k, 3)] = d(q[3])[k];
                a[(row + k, other)] = -d(q[other])[k];
                a[(row + k, 3 + other)] = -d(q[3 + other])[k];
            }
        }
        a
    }

    /// E_i (2×2: rows q̇_ai, q̇_bi) from joint angles, with `sin(q_b − q_a)` given (floored).
    fn e_block(&self, qa: f64, qb: f64, sin_g: f64) -> Matrix2<f64> {
        let r = 1.0 / (self.link * sin_g);
        Matrix2::new(r * qb.cos(), r * qb.sin(), -r * qa.cos(), -r * qa.sin())
    }

    /// Ė_i along the motion, for joint rates (q̇_a, q̇_b).
    fn e_dot_block(&self, qa: f64, qb: f64, sin_g: f64, cos_g: f64, qda: f64, qdb: f64) -> Matrix2<f64> {
        let r = 1.0 / (self.link * sin_g);
        let rdot_over_r = -cos_g / sin_g * (qdb - qda);
        self.e_block(qa, qb, sin_g) * rdot_over_r
            + Matrix2::new(-r * qb.sin() * qdb, r * qb.cos() * qdb, r * qa.sin() * qda, -r * qa.cos() * qda)
    }

    /// E (6×2) at joint angles q (not necessarily closed: used to integrate q̇ = E q̇_o).
    pub fn e_from_joints(&self, q: &[f64; 6]) -> SMatrix<f64, 6, 2> {
        let mut e = SMatrix::<f64, 6, 2>::zeros();
        for i in 0..3 {
            let sg = q[3 + i] - q[i];
            let s = sg.sin();
            let s = if s.abs() < SIN_FLOOR { SIN_FLOOR.copysign(s) } else { s };
            let b = self.e_block(q[i], q[3 + i], s);
            for k in 0..2 {
                e[(i, k)] = b[(0, k)];
                e[(3 + i, k)] = b[(1, k)];
            }
        }
        e
    }

    /// E (6×2) at the end-effector position.
    pub fn e_matrix(&self, x: f64, y: f64) -> SMatrix<f64, 6, 2> {
        let ch = self.chains(x, y);
        let mut e = SMatrix::<f64, 6, 2>::zeros();
        for (i, c) in ch.iter().enumerate() {
            let b = self.e_block(c.qa, c.qb, c.sin_g);
            for k in 0..2 {
                e[(i, k)] = b[(0, k)];
                e[(3 + i, k)] = b[(1, k)];
            }
        }
        e
    }

    /// Ė (6×2) along `q̇_o`.
    pub fn e_dot_matrix(&self, x: f64, y: f64, xd: f64, yd: f64) -> SMatrix<f64, 6, 2> {
        let ch = self.chains(x, y);
        let v = Vector2::new(xd, yd);
        let mut e = SMatrix::<f64, 6, 2>::zeros();
        for (i, c) in ch.iter().enumerate() {
            let q = self.e_block(c.qa, c.qb, c.sin_g) * v;
            let b = self.e_dot_block(c.qa, c.qb, c.sin_g, c.cos_g, q[0], q[1]);
            for k in 0..2 {
                e[(i, k)] = b[(0, k)];
                e[(3 + i, k)] = b[(1, k)];
            }
        }
        e
    }

    /// J (3×2): `q̇_a = J q̇_o`; `B = Jᵀ`.
    pub fn j_matrix(&self, x: f64, y: f64) -> SMatrix<f64, 3, 2> {
        self.e_matrix(x, y).fixed_rows::<3>(0).into_owned()
    }

    fn d_block(&self, i: usize, cos_ab: f64) -> Matrix2<f64> {
        let ab = self.theta[6 + i] * cos_ab;
        Matrix2::new(self.theta[i], ab, ab, self.theta[3 + i])
    }

    fn c_block(&self, i: usize, sin_ab: f64, qda: f64, qdb: f64) -> Matrix2<f64> {
        let t = self.theta[6 + i] * sin_ab;
        Matrix2::new(0.0, t * qdb, -t * qda, 0.0)
    }

    /// Joint-space inertia D_c (6×6, thesis ordering) at joint angles q.
    pub fn d_c(&self, q: &[f64; 6]) -> SMatrix<f64, 6, 6> {
        let mut d = SMatrix::<f64, 6, 6>::zeros();
        for i in 0..3 {
            let b = self.d_block(i, (q[i] - q[3 + i]).cos());
            d[(i, i)] = b[(0, 0)];
            d[(i, 3 + i)] = b[(0, 1)];
            d[(3 + i, i)] = b[(1, 0)];
            d[(3 + i, 3 + i)] = b[(1, 1)];
        }
        d
    }

    /// Joint-space Coriolis matrix C_c (6×6) at joint angles q and rates q̇.
    pub fn c_c(&self, q: &[f64; 6], qd: &[f64; 6]) -> SMatrix<f64, 6, 6> {
        let mut c = SMatrix::<f64, 6, 6>::zeros();
        for i in 0..3 {
            let b = self.c_block(i, (q[i] - q[3 + i]).sin(), qd[i], qd[3 + i]);
            c[(i, 3 + i)] = b[(0, 1)];
            c[(3 + i, i)] = b[(1, 0)];
        }
        c
    }

    /// Task-space M(q_o) = Eᵀ D_c E.
    pub fn mass_matrix(&self, x: f64, y: f64) -> Matrix2<f64> {
        let ch = self.chains(x, y);
        let mut m = Matrix2::zeros();
        for (i, c) in ch.iter().enumerate() {
            let e = self.e_block(c.qa, c.qb, c.sin_g);
            m += e.transpose() * self.d_block(i, c.cos_g) * e;
        }
        m
    }

    /// Task-space C(q_o, q̇_o) = Eᵀ (D_c Ė + C_c E).
    pub fn coriolis_matrix(&self, x: f64, y: f64, xd: f64, yd: f64) -> Matrix2<f64> {
        let ch = self.chains(x, y);
        let v = Vector2::new(xd, yd);
        let mut cm = Matrix2::zeros();
        for (i, c) in ch.iter().enumerate() {
            let e = self.e_block(c.qa, c.qb, c.sin_g);
            let qd = e * v;
            let ed = self.e_dot_block(c.qa, c.qb, c.sin_g, c.cos_g, qd[0], qd[1]);
            // cos(q_a − q_b) = cos γ, sin(q_a − q_b) = −sin γ
            cm += e.transpose() * (self.d_block(i, c.cos_g) * ed + self.c_block(i, -c.sin_g, qd[0], qd[1]) * e);
        }
        cm
    }

    /// Actuated joint rates `q̇_a = J q̇_o`.
    pub fn actuated_rates(&self, x: f64, y: f64, xd: f64, yd: f64) -> [f64; 3] {
        let ch = self.chains(x, y);
        let mut w = [0.0; 3];
        for (i, c) in ch.iter().enumerate() {
            let r = 1.0 / (self.link * c.sin_g);
            w[i] = r * (c.qb.cos() * xd + c.qb.sin() * yd);
        }
        w
    }

    /// Friction torques of the actuated joints, `f_ai = f_ci tanh(q̇_ai/ε) + f_vi q̇_ai`.
    pub fn friction_torques(&self, x: f64, y: f64, xd: f64, yd: f64) -> [f64; 3] {
        let w = self.actuated_rates(x, y, xd, yd);
        let mut f = [0.0; 3];
        for i in 0..3 {
            f[i] = self.fc[i] * smooth_sign(w[i], self.coulomb_smoothing) + self.fv[i] * w[i];
        }
        f
    }

    /// Task-space friction force `Jᵀ f_a`.
    pub fn friction_force(&self, x: f64, y: f64, xd: f64, yd: f64) -> Vector2<f64> {
        let f = self.friction_torques(x, y, xd, yd);
        self.generalized(x, y, &f)
    }

    /// `Jᵀ τ` for efforts τ of the three actuated joints.
    fn generalized(&self, x: f64, y: f64, tau: &[f64; 3]) -> Vector2<f64> {
        let ch = self.chains(x, y);
        let mut g = Vector2::zeros();
        for (i, c) in ch.iter().enumerate() {
            let r = 1.0 / (self.link * c.sin_g);
            g += Vector2::new(r * c.qb.cos(), r * c.qb.sin()) * tau[i];
        }
        g
    }

    /// Power dissipated by friction, `q̇_aᵀ f_a ≥ 0`.
    pub fn friction_power(&self, x: &DVector<f64>) -> f64 {
        let w = self.actuated_rates(x[0], x[1], x[2], x[3]);
        let f = self.friction_torques(x[0], x[1], x[2], x[3]);
        (0..3).map(|i| w[i] * f[i]).sum()
    }

    /// The full regressor `Y_π` (2×15) with `M v̇ + C v + Jᵀ f_a = Y_π π`.
    pub fn full_regressor(&self, q: &Vector2<f64>, qd: &Vector2<f64>, v: &Vector2<f64>, vd: &Vector2<f64>) -> SMatrix<f64, 2, N_PARAMS> {
        let ch = self.chains(q[0], q[1]);
        let mut y = SMatrix::<f64, 2, N_PARAMS>::zeros();
        for (i, c) in ch.iter().enumerate() {
            let e = self.e_block(c.qa, c.qb, c.sin_g);
            let jr = e * qd; // (q̇_a, q̇_b)
            let ed = self.e_dot_block(c.qa, c.qb, c.sin_g, c.cos_g, jr[0], jr[1]);
            let u = e * v;
            let ud = e * vd + ed * v;
            let ea = Vector2::new(e[(0, 0)], e[(0, 1)]);
            let eb = Vector2::new(e[(1, 0)], e[(1, 1)]);
            let (cab, sab) = (c.cos_g, -c.sin_g); // cos(q_a − q_b), sin(q_a − q_b)
            let col_a = ea * ud[0];
            let col_b = eb * ud[1];
            let col_ab = (ea * ud[1] + eb * ud[0]) * cab + (ea * (jr[1] * u[1]) - eb * (jr[0] * u[0])) * sab;
            let col_fv = ea * jr[0];
            let col_fc = ea * smooth_sign(jr[0], self.coulomb_smoothing);
            for (k, col) in [(i, col_a), (3 + i, col_b), (6 + i, col_ab), (9 + i, col_fv), (12 + i, col_fc)] {
                y[(0, k)] = col[0];
                y[(1, k)] = col[1];
            }
        }
        y
    }

    fn unpack(x: &DVector<f64>) -> (f64, f64, f64, f64) {
        (x[0], x[1], x[2], x[3])
    }
}

impl Plant for ManipulatorCh7 {
    fn name(&self) -> &'static str {
        "manipulator_ch7"
    }
    fn state_dim(&self) -> usize {
        4
    }
    fn n_outputs(&self) -> usize {
        2
    }
    fn n_actuators(&self) -> usize {
        3
    }
    fn output_names(&self) -> Vec<String> {
        vec!["x".into(), "y".into()]
    }
    fn physical_units(&self) -> PhysicalUnits {
        PhysicalUnits {
            outputs: &["m", "m"],
            effort: "N\u{b7}m",
        }
    }
    /// `q̈_o = M⁻¹ (Jᵀ(τ_a − f_a) − C q̇_o)`.
    fn derivative(&self, x: &DVector<f64>, tau: &DVector<f64>, dx: &mut DVector<f64>) {
        let (px, py, vx, vy) = Self::unpack(x);
        let v = Vector2::new(vx, vy);
        let f = self.friction_torques(px, py, vx, vy);
        let net = [tau[0] - f[0], tau[1] - f[1], tau[2] - f[2]];
        let rhs = self.generalized(px, py, &net) - self.coriolis_matrix(px, py, vx, vy) * v;
        let acc = self.mass_matrix(px, py).try_inverse().map_or(Vector2::zeros(), |mi| mi * rhs);
        dx[0] = vx;
        dx[1] = vy;
        dx[2] = if acc[0].is_finite() { acc[0] } else { 0.0 };
        dx[3] = if acc[1].is_finite() { acc[1] } else { 0.0 };
    }
    fn output(&self, x: &DVector<f64>, y: &mut DVector<f64>) {
        y[0] = x[0];
        y[1] = x[1];
    }
    /// `B = Jᵀ` (2×3): column j is `r_j (cos q_bj, sin q_bj)`.
    fn input_matrix(&self, x: &DVector<f64>, b: &mut DMatrix<f64>) {
        let j = self.j_matrix(x[0], x[1]);
        for r in 0..2 {
            for c in 0..3 {
                b[(r, c)] = j[(c, r)];
            }
        }
    }
    fn energy(&self, x: &DVector<f64>) -> f64 {
        let v = Vector2::new(x[2], x[3]);
        0.5 * v.dot(&(self.mass_matrix(x[0], x[1]) * v))
    }
    /// `q̇_oᵀ Jᵀ τ_a = q̇_aᵀ τ_a`.
    fn input_power(&self, x: &DVector<f64>, tau: &DVector<f64>) -> f64 {
        let w = self.actuated_rates(x[0], x[1], x[2], x[3]);
        (0..3).map(|i| w[i] * tau[i]).sum()
    }
    fn initial_state(&self, y0: &[f64], ydot0: &[f64]) -> Result<DVector<f64>, PlantError> {
        if y0.len() != 2 || ydot0.len() != 2 {
            return Err(PlantError::InvalidInitial("manipulator_ch7 has 2 outputs (x, y)".into()));
        }
        let x = DVector::from_vec(vec![y0[0], y0[1], ydot0[0], ydot0[1]]);
        self.check_state(&x)
            .map_err(|e| PlantError::InvalidInitial(format!("initial end-effector position: {e}")))?;
        Ok(x)
    }
    /// Every chain regular on its branch: `|O − A_i| < 2l` and `|sin(q_bi − q_ai)| ≥ singular_sin`.
    fn check_state(&self, x: &DVector<f64>) -> Result<(), PlantError> {
        if x.iter().any(|v| !v.is_finite()) {
            return Err(PlantError::Singular("manipulator_ch7: the state is not finite".into()));
        }
        let ch = self.chains(x[0], x[1]);
        for (i, c) in ch.iter().enumerate() {
            if c.sin_abs < self.singular_sin {
                let how = if c.dist >= 2.0 * self.link {
                    "out of reach"
                } else if c.cos_g > 0.0 {
                    "fully stretched"
                } else {
                    "folded back"
                };
                return Err(PlantError::Singular(format!(
                    "chain {} singular ({how}): |sin(q_b{} − q_a{})| = {:.3e} < singular_sin = {} at |O − A{}| = {:.6} m (2l = {} m)",
                    i + 1,
                    i + 1,
                    i + 1,
                    c.sin_abs,
                    self.singular_sin,
                    i + 1,
                    c.dist,
                    2.0 * self.link
                )));
            }
        }
        Ok(())
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        &PARAM_NAMES
    }
    fn set_parameter(&mut self, name: &str, value: f64) -> Result<(), PlantError> {
        let k = Self::param_index(name).ok_or_else(|| PlantError::UnknownParameter {
            name: name.to_string(),
            known: PARAM_NAMES.iter().map(|s| s.to_string()).collect(),
        })?;
        self.check_value(k, value)?;
        let mut next = self.clone();
        match k {
            0..=8 => next.theta[k] = value,
            9..=11 => next.fv[k - 9] = value,
            _ => next.fc[k - 12] = value,
        }
        next.validate()?;
        *self = next;
        Ok(())
    }
    fn as_lagrangian(&self) -> Option<&dyn LagrangianModel> {
        Some(self)
    }
}

impl LagrangianModel for ManipulatorCh7 {
    fn n(&self) -> usize {
        2
    }
    fn m(&self) -> usize {
        3
    }
    fn p(&self) -> usize {
        self.unknown.len()
    }
    fn param_names(&self) -> Vec<String> {
        self.unknown.iter().map(|&k| PARAM_NAMES[k].to_string()).collect()
    }
    fn split(&self, x: &DVector<f64>, q: &mut DVector<f64>, qd: &mut DVector<f64>) {
        q[0] = x[0];
        q[1] = x[1];
        qd[0] = x[2];
        qd[1] = x[3];
    }
    fn mass(&self, q: &DVector<f64>, m: &mut DMatrix<f64>) {
        m.copy_from(&self.mass_matrix(q[0], q[1]));
    }
    fn coriolis(&self, q: &DVector<f64>, qd: &DVector<f64>, c: &mut DMatrix<f64>) {
        c.copy_from(&self.coriolis_matrix(q[0], q[1], qd[0], qd[1]));
    }
    /// Horizontal plane: G = 0 (friction is in the regressor, see the module doc).
    fn gravity(&self, _q: &DVector<f64>, g: &mut DVector<f64>) {
        g.fill(0.0);
    }
    fn input(&self, q: &DVector<f64>, b: &mut DMatrix<f64>) {
        let j = self.j_matrix(q[0], q[1]);
        for r in 0..2 {
            for c in 0..3 {
                b[(r, c)] = j[(c, r)];
            }
        }
    }
    /// Y = the columns of the unknown parameters, F = the known columns times their values.
    fn regressor(
        &self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        v: &DVector<f64>,
        vd: &DVector<f64>,
        y: &mut DMatrix<f64>,
        f: &mut DVector<f64>,
    ) {
        let yp = self.full_regressor(
            &Vector2::new(q[0], q[1]),
            &Vector2::new(qd[0], qd[1]),
            &Vector2::new(v[0], v[1]),
            &Vector2::new(vd[0], vd[1]),
        );
        let pi = self.params();
        let mut known = Vector2::zeros();
        for k in 0..N_PARAMS {
            if !self.unknown.contains(&k) {
                known += yp.column(k) * pi[k];
            }
        }
        for (c, &k) in self.unknown.iter().enumerate() {
            y[(0, c)] = yp[(0, k)];
            y[(1, c)] = yp[(1, k)];
        }
        f[0] = known[0];
        f[1] = known[1];
    }
    fn true_params(&self) -> DVector<f64> {
        let pi = self.params();
        DVector::from_iterator(self.unknown.len(), self.unknown.iter().map(|&k| pi[k]))
    }
}
