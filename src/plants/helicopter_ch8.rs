//! The helicopter of thesis ch. 8: a body held by six two-link robotic legs whose feet stand on
//! uneven ground, with the body's mass M_c and inertias I_r, I_p unknown to the controller.
//!
//! **Body.** Outputs `q_o = (h, φ, θ)`: heave h (height of the body's centre, which carries the
//! hips), roll φ (positive: right side down, i.e. the left side, y > 0, up) and pitch θ
//! (positive: nose up), with x forward, y left, z up. The landing gear acts only on these three
//! (thesis §8.1.1); x, y and yaw are held by the helicopter. Hip i sits at `(a_i, b_i)` in the
//! body plane (thesis §8.4.1: (1, 0), (0.866, ±0.5), (−1, 0), (−0.866, ±0.5); the thesis prints
//! (−0.866, 0.5) twice — the sixth is (−0.866, −0.5)). The body is modelled as the thesis's
//! eq. 8.30 does, with constant moment arms: its points move vertically,
//!
//! ```text
//!   z_i = h + b_i φ + a_i θ = n_iᵀ q_o,     n_i = (1, b_i, a_i)
//!   T_body = ½ (M_c ḣ² + I_r φ̇² + I_p θ̇²),   V_body = M_c g h
//! ```
//!
//! (the small-angle body: a rigid rotation would also move the hips horizontally by
//! `r(1 − cos)` ≈ 5 mm at 0.1 rad, and couple roll and pitch in the kinetic energy at second
//! order; both are neglected, exactly as eq. 8.30 neglects them, so the model stays an exact
//! Lagrangian system in q_o).
//!
//! **Legs.** Leg i is a planar two-link arm (links of mass m, inertia I about the centre of
//! mass, length l, centre of mass at l/2) in the fixed vertical plane through its hip and the
//! body's vertical axis, i.e. spanned by `u_i = (a_i, b_i)/r_i` (r_i = |(a_i, b_i)|) and e_z.
//! Its foot is pinned (passive revolute, axis ⊥ the plane) to the ground point at radial
//! distance `d_i` outside the hip, height `g_i` (uneven ground). In the plane, s along u_i from
//! the hip's vertical line, angles measured from the downward vertical toward +s:
//!
//! ```text
//!   hip (0, z_i),  knee (l sin α₁, z_i − l cos α₁),  foot (l sin α₁ + l sin α₂, z_i − l cos α₁ − l cos α₂) = (d_i, g_i)
//! ```
//!
//! α₁, α₂ are the absolute angles of the upper and lower link. How the planar leg fits the
//! body's motion: the hips move vertically (above), so they stay in their leg planes; the
//! upper joint's housing is fixed to the body for rotations in the leg plane and carries a
//! passive hinge about the radial axis u_i, so body rotation out of the leg plane does not
//! tilt the leg plane. The housing therefore turns with the body's tilt in the leg plane,
//!
//! ```text
//!   β_i = (b_i φ + a_i θ)/r_i = m_iᵀ q_o,    m_i = (0, b_i, a_i)/r_i   (slope of the body along u_i)
//! ```
//!
//! and the actuated joint angles are (actuator i: upper joint of leg i, actuator 6 + i: its
//! lower joint — the knee)
//!
//! ```text
//!   q_u,i = α₁ − β_i   (upper link relative to the body),    q_l,i = α₂ − α₁   (knee)
//! ```
//!
//! **Inverse kinematics** (knee outward, away from the body): with `Δ = z_i − g_i`,
//! `D = √(d_i² + Δ²)`, `γ = atan2(d_i, Δ)` (direction hip → foot) and `δ = acos(D / 2l)`,
//! `α₁ = γ + δ`, `α₂ = γ − δ`, so `q_l = −2δ ∈ (−π, 0)`. The leg is singular when
//! `sin q_l = 0`: stretched (D = 2l) or folded (D = 0, impossible for d_i > 0).
//! **Differential kinematics** from the closure `l(sin α₁ + sin α₂) = d_i`,
//! `z_i − l(cos α₁ + cos α₂) = g_i`:
//!
//! ```text
//!   α̇₁ = k₁ ż_i,  α̇₂ = k₂ ż_i,   k₁ = cos α₂ / (l S),  k₂ = −cos α₁ / (l S),  S = sin(α₂ − α₁)
//!   k₁' = (−sin α₂ k₂ S − cos α₂ S')/(l S²),  k₂' = (sin α₁ k₁ S + cos α₁ S')/(l S²),  S' = cos(α₂ − α₁)(k₂ − k₁)
//! ```
//!
//! (′ = d/dz_i), hence `q̇ = E(q_o) q̇_o` with the rows of E (12 × 3)
//!
//! ```text
//!   E_u,i = k₁ n_iᵀ − m_iᵀ,    E_l,i = (k₂ − k₁) n_iᵀ
//! ```
//!
//! **Leg dynamics.** In the leg's coordinates `ξ_i = (z_i, α₁, α₂)`, with l_c = l/2:
//!
//! ```text
//!   T_i = ½ ξ̇ᵀ D(ξ) ξ̇,   D = [[2m,              m(l_c+l) sin α₁,      m l_c sin α₂         ],
//!                              [m(l_c+l) sin α₁, m(l_c² + l²) + I,     m l l_c cos(α₁ − α₂) ],
//!                              [m l_c sin α₂,    m l l_c cos(α₁ − α₂), m l_c² + I           ]]
//!   V_i = m g (2 z_i − (l_c + l) cos α₁ − l_c cos α₂)
//! ```
//!
//! On the closure `ξ̇_i = κ_i ż_i`, `κ_i = (1, k₁, k₂)`: every leg is a one-degree-of-freedom
//! mechanism driven by its hip height, with effective mass and potential
//!
//! ```text
//!   μ_i(z) = κᵀ D κ,   μ_i' = 2 κᵀ D κ' + κᵀ D' κ   (κ' = (0, k₁', k₂'), D' = Σ_a ∂D/∂α_a k_a),
//!   V_i'(z) = m g (2 + (l_c + l) sin α₁ k₁ + l_c sin α₂ k₂)
//! ```
//!
//! **Combined by virtual work** (thesis eq. 8.6, with the legs' coordinates ξ_i instead of
//! joint angles only, since the hips move): `δW = Σ_j τ_j δq_j = τᵀ E δq_o`, so B = Eᵀ, and
//! `T = T_body + Σ ½ μ_i (n_iᵀ q̇_o)²`, `V = V_body + Σ V_i(n_iᵀ q_o)` give
//!
//! ```text
//!   M(q_o) q̈_o + C(q_o, q̇_o) q̇_o + G(q_o) = Eᵀ τ
//!   M = diag(M_c, I_r, I_p) + Σ μ_i n_i n_iᵀ,    C = Σ ½ μ_i' ż_i n_i n_iᵀ   (ż_i = n_iᵀ q̇_o)
//!   G = (M_c g, 0, 0) + Σ V_i' n_i
//! ```
//!
//! M is symmetric positive definite (diag(M_c, I_r, I_p) > 0, the legs' terms ≥ 0); the
//! Christoffel symbols of M are `½ μ_i' n_ik n_ij n_il`, which is the C above, and `Ṁ = Σ μ_i'
//! ż_i n_i n_iᵀ = 2C`, so `Ṁ − 2C = 0` (skew); `d/dt(T + V) = q̇_oᵀ Eᵀ τ = Σ τ_j q̇_j`.
//! (This is eq. 8.6's `Eᵀ D_m E + J_b D_o` and `Eᵀ(D_m Ė + C_m E) + J_b C_o` with the leg
//! Jacobian `ξ̇_i = κ_i n_iᵀ q̇_o`.)
//!
//! **Linear parameterization**, `θ* = (M_c, I_r, I_p)`, the legs known:
//!
//! ```text
//!   M v̇ + C v + G = Y θ* + F,   Y = [[v̇₁ + g, 0, 0], [0, v̇₂, 0], [0, 0, v̇₃]]
//!   F = Σ n_i (μ_i n_iᵀ v̇ + ½ μ_i' (n_iᵀ q̇_o)(n_iᵀ v) + V_i')
//! ```
//!
//! Deviations from the thesis: eq. 8.30's moment arms are mislabelled (its roll equation has
//! the x-arms 0.866 and its pitch equation the y-arms 0.5); here roll takes the y-arms b_i and
//! pitch the x-arms a_i. Its flight-dynamics factors F_r, F_p, F_m are taken as 1 (the rotor
//! carries no load: landed). The thesis gives no foot positions; the ones chosen
//! ([`HelicopterCh8::default`]) keep every leg well inside its reach at the reference.
//! The true M_c, I_r, I_p can change during a run ([`Plant::set_parameter`]: `m_c`, `i_r`,
//! `i_p`), as in the thesis's run where the mass drops to 0.9 M_c at the failure.

use super::{LagrangianModel, PhysicalUnits, Plant, PlantError};
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};

/// Number of legs.
pub const LEGS: usize = 6;

/// Hip positions (a_i, b_i) in the body plane, thesis §8.4.1 (the sixth corrected to (−0.866, −0.5)).
pub const HIPS: [[f64; 2]; LEGS] = [[1.0, 0.0], [0.866, 0.5], [0.866, -0.5], [-1.0, 0.0], [-0.866, 0.5], [-0.866, -0.5]];

/// `check_state` reports a leg as singular when `|sin q_l|` falls below this (D within 0.03 %
/// of the 2l reach).
pub const MIN_SIN_KNEE: f64 = 0.05;

/// Floor on `|sin q_l|` inside the model so that it stays finite up to (and past) the singular
/// configuration that `check_state` reports.
const SIN_FLOOR: f64 = 1e-6;

/// The helicopter of thesis ch. 8: the body's true parameters (the `[system]` keys of the same
/// names), the legs and the ground under the feet.
#[derive(Debug, Clone, PartialEq)]
pub struct HelicopterCh8 {
    /// body mass M_c (kg), unknown to the controller
    pub m_c: f64,
    /// body roll inertia I_r (kg·m²), unknown to the controller
    pub i_r: f64,
    /// body pitch inertia I_p (kg·m²), unknown to the controller
    pub i_p: f64,
    /// mass of each link (kg)
    pub m_link: f64,
    /// inertia of each link about its centre of mass (kg·m²)
    pub i_link: f64,
    /// length of each link (m)
    pub l_link: f64,
    /// gravitational acceleration (m/s²)
    pub g: f64,
    /// hips (a_i, b_i) in the body plane (m)
    pub hips: [[f64; 2]; LEGS],
    /// radial distance d_i of each foot outside its hip (m)
    pub foot_offset: [f64; LEGS],
    /// ground height g_i under each foot (m)
    pub ground: [f64; LEGS],
}

impl Default for HelicopterCh8 {
    /// Thesis §8.4.1: M_c = 500 kg, I_r = I_p = 100 kg·m², links 10 kg, 5 kg·m², 1 m; the feet
    /// (not given in the thesis) 0.5 m radially outside the hips on ground at heights
    /// 0.10, −0.05, 0.15, −0.10, 0.05, 0 m; g = 9.81 m/s².
    fn default() -> Self {
        Self {
            m_c: 500.0,
            i_r: 100.0,
            i_p: 100.0,
            m_link: 10.0,
            i_link: 5.0,
            l_link: 1.0,
            g: 9.81,
            hips: HIPS,
            foot_offset: [0.5; LEGS],
            ground: [0.10, -0.05, 0.15, -0.10, 0.05, 0.0],
        }
    }
}

/// One leg at one hip height: its configuration, closure derivatives, effective mass and
/// potential (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegState {
    /// hip height z_i (m)
    pub z: f64,
    /// hip-to-foot distance D (m)
    pub reach: f64,
    /// absolute angle α₁ of the upper link from the downward vertical (rad)
    pub alpha1: f64,
    /// absolute angle α₂ of the lower link from the downward vertical (rad)
    pub alpha2: f64,
    /// sin q_l = sin(α₂ − α₁) (as used, i.e. after the floor)
    pub sin_knee: f64,
    /// k₁ = dα₁/dz (rad/m)
    pub k1: f64,
    /// k₂ = dα₂/dz (rad/m)
    pub k2: f64,
    /// k₁' = dk₁/dz (rad/m²)
    pub dk1: f64,
    /// k₂' = dk₂/dz (rad/m²)
    pub dk2: f64,
    /// effective mass μ of the leg along its hip height (kg)
    pub mu: f64,
    /// dμ/dz (kg/m)
    pub dmu: f64,
    /// potential V_i of the leg (J)
    pub potential: f64,
    /// dV_i/dz (N)
    pub dpotential: f64,
}

impl HelicopterCh8 {
    /// n_i = (1, b_i, a_i): hip i's height is `z_i = n_iᵀ q_o`.
    pub fn n_vec(&self, i: usize) -> Vector3<f64> {
        Vector3::new(1.0, self.hips[i][1], self.hips[i][0])
    }
    /// m_i = (0, b_i, a_i)/r_i: the body's slope along leg i's plane is `β_i = m_iᵀ q_o`.
    pub fn m_vec(&self, i: usize) -> Vector3<f64> {
        let [a, b] = self.hips[i];
        let r = a.hypot(b);
        Vector3::new(0.0, b / r, a / r)
    }
    fn radial(&self, i: usize) -> (f64, f64) {
        let [a, b] = self.hips[i];
        let r = a.hypot(b);
        (a / r, b / r)
    }
    /// World position of hip i at body pose q_o.
    pub fn hip_point(&self, i: usize, q: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(self.hips[i][0], self.hips[i][1], self.n_vec(i).dot(q))
    }
    /// World position of foot i's ground point.
    pub fn foot_point(&self, i: usize) -> Vector3<f64> {
        let (ux, uy) = self.radial(i);
        let d = self.foot_offset[i];
        Vector3::new(self.hips[i][0] + d * ux, self.hips[i][1] + d * uy, self.ground[i])
    }

    /// Leg i at hip height z (module doc). Finite for every z; past the reach the knee is
    /// clamped straight and `sin_knee` floored (check_state reports it).
    pub fn leg(&self, i: usize, z: f64) -> LegState {
        let (m, inertia, l, g) = (self.m_link, self.i_link, self.l_link, self.g);
        let lc = 0.5 * l;
        let d = self.foot_offset[i];
        let dz = z - self.ground[i];
        let reach = d.hypot(dz);
        let gamma = d.atan2(dz);
        let delta = (reach / (2.0 * l)).clamp(-1.0, 1.0).acos();
        let (a1, a2) = (gamma + delta, gamma - delta);
        let (s1, c1) = a1.sin_cos();
        let (s2, c2) = a2.sin_cos();
        let (mut s, cq) = (a2 - a1).sin_cos();
        if s.abs() < SIN_FLOOR {
            s = -SIN_FLOOR; // the outward knee has q_l < 0
        }
        let k1 = c2 / (l * s);
        let k2 = -c1 / (l * s);
        let ds = cq * (k2 - k1);
        let dk1 = (-s2 * k2 * s - c2 * ds) / (l * s * s);
        let dk2 = (s1 * k1 * s + c1 * ds) / (l * s * s);
        // D(ξ) and its z-derivative along the closure
        let d_zz = 2.0 * m;
        let d_z1 = m * (lc + l) * s1;
        let d_z2 = m * lc * s2;
        let d_11 = m * (lc * lc + l * l) + inertia;
        let c12 = (a1 - a2).cos();
        let d_12 = m * l * lc * c12;
        let d_22 = m * lc * lc + inertia;
        let dd_z1 = m * (lc + l) * c1 * k1;
        let dd_z2 = m * lc * c2 * k2;
        let dd_12 = -m * l * lc * (a1 - a2).sin() * (k1 - k2);
        let mu = d_zz + 2.0 * d_z1 * k1 + 2.0 * d_z2 * k2 + d_11 * k1 * k1 + 2.0 * d_12 * k1 * k2 + d_22 * k2 * k2;
        let dmu = 2.0 * (d_z1 * dk1 + d_z2 * dk2 + d_11 * k1 * dk1 + d_12 * (dk1 * k2 + k1 * dk2) + d_22 * k2 * dk2)
            + 2.0 * dd_z1 * k1
            + 2.0 * dd_z2 * k2
            + 2.0 * dd_12 * k1 * k2;
        let potential = m * g * (2.0 * z - (lc + l) * c1 - lc * c2);
        let dpotential = m * g * (2.0 + (lc + l) * s1 * k1 + lc * s2 * k2);
        LegState {
            z,
            reach,
            alpha1: a1,
            alpha2: a2,
            sin_knee: s,
            k1,
            k2,
            dk1,
            dk2,
            mu,
            dmu,
            potential,
            dpotential,
        }
    }

    /// Every leg at body pose q_o.
    pub fn legs(&self, q: &Vector3<f64>) -> [LegState; LEGS] {
        std::array::from_fn(|i| self.leg(i, self.n_vec(i).dot(q)))
    }

    /// M(q_o), the inertia matrix in the body's outputs.
    pub fn mass_matrix(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        let legs = self.legs(q);
        self.mass_from(&legs)
    }
    fn mass_from(&self, legs: &[LegState; LEGS]) -> Matrix3<f64> {
        let mut m = Matrix3::from_diagonal(&Vector3::new(self.m_c, self.i_r, self.i_p));
        for (i, leg) in legs.iter().enumerate() {
            let n = self.n_vec(i);
            m += n * n.transpose() * leg.mu;
        }
        m
    }
    /// C(q_o, q̇_o), the Coriolis matrix in the body's outputs.
    pub fn coriolis_matrix(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Matrix3<f64> {
        let legs = self.legs(q);
        self.coriolis_from(&legs, qd)
    }
    fn coriolis_from(&self, legs: &[LegState; LEGS], qd: &Vector3<f64>) -> Matrix3<f64> {
        let mut c = Matrix3::zeros();
        for (i, leg) in legs.iter().enumerate() {
            let n = self.n_vec(i);
            c += n * n.transpose() * (0.5 * leg.dmu * n.dot(qd));
        }
        c
    }
    /// G(q_o), the gravity force in the body's outputs (N, N·m).
    pub fn gravity_vector(&self, q: &Vector3<f64>) -> Vector3<f64> {
        let legs = self.legs(q);
        self.gravity_from(&legs)
    }
    fn gravity_from(&self, legs: &[LegState; LEGS]) -> Vector3<f64> {
        let mut g = Vector3::new(self.m_c * self.g, 0.0, 0.0);
        for (i, leg) in legs.iter().enumerate() {
            g += self.n_vec(i) * leg.dpotential;
        }
        g
    }
    /// E(q_o): q̇ = E q̇_o, rows 0..6 the upper joints of legs 1–6, rows 6..12 the knees.
    pub fn jacobian(&self, q: &Vector3<f64>) -> SMatrix<f64, 12, 3> {
        let legs = self.legs(q);
        self.jacobian_from(&legs)
    }
    fn jacobian_from(&self, legs: &[LegState; LEGS]) -> SMatrix<f64, 12, 3> {
        let mut e = SMatrix::<f64, 12, 3>::zeros();
        for (i, leg) in legs.iter().enumerate() {
            let n = self.n_vec(i);
            let up = n * leg.k1 - self.m_vec(i);
            let low = n * (leg.k2 - leg.k1);
            for c in 0..3 {
                e[(i, c)] = up[c];
                e[(LEGS + i, c)] = low[c];
            }
        }
        e
    }
    /// The 12 actuated joint angles (q_u,1..6, q_l,1..6) at body pose q_o.
    pub fn joint_angles(&self, q: &Vector3<f64>) -> SVector<f64, 12> {
        let legs = self.legs(q);
        let mut out = SVector::<f64, 12>::zeros();
        for (i, leg) in legs.iter().enumerate() {
            out[i] = leg.alpha1 - self.m_vec(i).dot(q);
            out[LEGS + i] = leg.alpha2 - leg.alpha1;
        }
        out
    }
    /// Forward kinematics: where the feet are for body pose q_o and joint angles `joints`
    /// (for the chain-closure check: they must stay on [`HelicopterCh8::foot_point`]).
    pub fn feet_from_joints(&self, q: &Vector3<f64>, joints: &SVector<f64, 12>) -> [Vector3<f64>; LEGS] {
        std::array::from_fn(|i| {
            let l = self.l_link;
            let a1 = joints[i] + self.m_vec(i).dot(q);
            let a2 = a1 + joints[LEGS + i];
            let s = l * (a1.sin() + a2.sin());
            let (ux, uy) = self.radial(i);
            let hip = self.hip_point(i, q);
            Vector3::new(hip[0] + s * ux, hip[1] + s * uy, hip[2] - l * (a1.cos() + a2.cos()))
        })
    }
    /// Mechanical energy T + V at (q_o, q̇_o).
    pub fn energy_at(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> f64 {
        let legs = self.legs(q);
        let t = 0.5 * qd.dot(&(self.mass_from(&legs) * qd));
        t + self.m_c * self.g * q[0] + legs.iter().map(|l| l.potential).sum::<f64>()
    }

    fn unpack(x: &DVector<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]))
    }
    fn vec3(v: &DVector<f64>) -> Vector3<f64> {
        Vector3::new(v[0], v[1], v[2])
    }
    /// Eᵀ τ
    fn generalized_force(&self, legs: &[LegState; LEGS], tau: &DVector<f64>) -> Vector3<f64> {
        let mut f = Vector3::zeros();
        for (i, leg) in legs.iter().enumerate() {
            let n = self.n_vec(i);
            f += (n * leg.k1 - self.m_vec(i)) * tau[i] + n * ((leg.k2 - leg.k1) * tau[LEGS + i]);
        }
        f
    }
    /// The first leg (1-based) whose knee is (nearly) straight or folded, with its state.
    fn singular_leg(&self, q: &Vector3<f64>) -> Option<(usize, LegState)> {
        self.legs(q)
            .into_iter()
            .enumerate()
            .find(|(_, l)| !(l.sin_knee.abs() >= MIN_SIN_KNEE) || l.reach >= 2.0 * self.l_link)
    }
}

impl Plant for HelicopterCh8 {
    fn name(&self) -> &'static str {
        "helicopter_ch8"
    }
    fn state_dim(&self) -> usize {
        6
    }
    fn n_outputs(&self) -> usize {
        3
    }
    fn n_actuators(&self) -> usize {
        12
    }
    fn output_names(&self) -> Vec<String> {
        vec!["h".into(), "roll".into(), "pitch".into()]
    }
    fn physical_units(&self) -> PhysicalUnits {
        PhysicalUnits {
            outputs: &["m", "rad", "rad"],
            effort: "N\u{b7}m",
        }
    }
    fn derivative(&self, x: &DVector<f64>, tau: &DVector<f64>, dx: &mut DVector<f64>) {
        let (q, qd) = Self::unpack(x);
        let legs = self.legs(&q);
        let rhs = self.generalized_force(&legs, tau) - self.coriolis_from(&legs, &qd) * qd - self.gravity_from(&legs);
        let qdd = self.mass_from(&legs).cholesky().expect("M is positive definite").solve(&rhs);
        for i in 0..3 {
            dx[i] = qd[i];
            dx[3 + i] = qdd[i];
        }
    }
    fn output(&self, x: &DVector<f64>, y: &mut DVector<f64>) {
        for i in 0..3 {
            y[i] = x[i];
        }
    }
    fn input_matrix(&self, x: &DVector<f64>, b: &mut DMatrix<f64>) {
        let e = self.jacobian(&Vector3::new(x[0], x[1], x[2]));
        for r in 0..3 {
            for c in 0..12 {
                b[(r, c)] = e[(c, r)];
            }
        }
    }
    fn energy(&self, x: &DVector<f64>) -> f64 {
        let (q, qd) = Self::unpack(x);
        self.energy_at(&q, &qd)
    }
    fn input_power(&self, x: &DVector<f64>, tau: &DVector<f64>) -> f64 {
        let (q, qd) = Self::unpack(x);
        qd.dot(&self.generalized_force(&self.legs(&q), tau))
    }
    fn initial_state(&self, y0: &[f64], ydot0: &[f64]) -> Result<DVector<f64>, PlantError> {
        if y0.len() != 3 || ydot0.len() != 3 {
            return Err(PlantError::InvalidInitial("helicopter_ch8 has 3 outputs (h, roll, pitch)".into()));
        }
        let q = Vector3::new(y0[0], y0[1], y0[2]);
        if let Some((i, leg)) = self.singular_leg(&q) {
            return Err(PlantError::InvalidInitial(format!(
                "leg {} cannot reach its foot with its knee bent: hip-to-foot distance {:.4} m (reach 2l = {} m)",
                i + 1,
                leg.reach,
                2.0 * self.l_link
            )));
        }
        Ok(DVector::from_vec(vec![y0[0], y0[1], y0[2], ydot0[0], ydot0[1], ydot0[2]]))
    }
    fn check_state(&self, x: &DVector<f64>) -> Result<(), PlantError> {
        let q = Vector3::new(x[0], x[1], x[2]);
        match self.singular_leg(&q) {
            None => Ok(()),
            Some((i, leg)) => Err(PlantError::Singular(format!(
                "leg {} is stretched: hip-to-foot distance {:.4} m against its reach 2l = {} m (sin of the knee angle {:.2e}), so E and M are singular",
                i + 1,
                leg.reach,
                2.0 * self.l_link,
                (leg.alpha2 - leg.alpha1).sin()
            ))),
        }
    }
    fn parameter_names(&self) -> &'static [&'static str] {
        &["m_c", "i_r", "i_p"]
    }
    fn set_parameter(&mut self, name: &str, value: f64) -> Result<(), PlantError> {
        let slot = match name {
            "m_c" => &mut self.m_c,
            "i_r" => &mut self.i_r,
            "i_p" => &mut self.i_p,
            _ => return Err(PlantError::unknown_parameter(name, self.parameter_names())),
        };
        if !(value.is_finite() && value > 0.0) {
            return Err(PlantError::InvalidParameter {
                name: name.to_string(),
                value,
                expected: "a positive finite mass or inertia".into(),
            });
        }
        *slot = value;
        Ok(())
    }
    fn as_lagrangian(&self) -> Option<&dyn LagrangianModel> {
        Some(self)
    }
}

impl LagrangianModel for HelicopterCh8 {
    fn n(&self) -> usize {
        3
    }
    fn m(&self) -> usize {
        12
    }
    fn p(&self) -> usize {
        3
    }
    fn param_names(&self) -> Vec<String> {
        vec!["M_c".into(), "I_r".into(), "I_p".into()]
    }
    fn split(&self, x: &DVector<f64>, q: &mut DVector<f64>, qd: &mut DVector<f64>) {
        for i in 0..3 {
            q[i] = x[i];
            qd[i] = x[3 + i];
        }
    }
    fn mass(&self, q: &DVector<f64>, m: &mut DMatrix<f64>) {
        m.copy_from(&self.mass_matrix(&Self::vec3(q)));
    }
    fn coriolis(&self, q: &DVector<f64>, qd: &DVector<f64>, c: &mut DMatrix<f64>) {
        c.copy_from(&self.coriolis_matrix(&Self::vec3(q), &Self::vec3(qd)));
    }
    fn gravity(&self, q: &DVector<f64>, g: &mut DVector<f64>) {
        g.copy_from(&self.gravity_vector(&Self::vec3(q)));
    }
    fn input(&self, q: &DVector<f64>, b: &mut DMatrix<f64>) {
        let e = self.jacobian(&Self::vec3(q));
        for r in 0..3 {
            for c in 0..12 {
                b[(r, c)] = e[(c, r)];
            }
        }
    }
    fn regressor(
        &self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        v: &DVector<f64>,
        vd: &DVector<f64>,
        y: &mut DMatrix<f64>,
        f: &mut DVector<f64>,
    ) {
        let (q, qd, v, vd) = (Self::vec3(q), Self::vec3(qd), Self::vec3(v), Self::vec3(vd));
        y.fill(0.0);
        y[(0, 0)] = vd[0] + self.g;
        y[(1, 1)] = vd[1];
        y[(2, 2)] = vd[2];
        let legs = self.legs(&q);
        let mut known = Vector3::zeros();
        for (i, leg) in legs.iter().enumerate() {
            let n = self.n_vec(i);
            known += n * (leg.mu * n.dot(&vd) + 0.5 * leg.dmu * n.dot(&qd) * n.dot(&v) + leg.dpotential);
        }
        f.copy_from(&known);
    }
    fn true_params(&self) -> DVector<f64> {
        DVector::from_vec(vec![self.m_c, self.i_r, self.i_p])
    }
}
