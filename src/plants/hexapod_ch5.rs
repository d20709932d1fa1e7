//! The hexapod pointing platform of thesis ch. 5: six struts drive the orientation θ ∈ R³ of a
//! platform about a fixed pivot (known parameters, backstepping form).
//!
//! # Geometry (home pose)
//!
//! Base fixed (the thesis's χ_b = const, so every base-motion term of eq. 5.5 — P, C̄, Q̄, P₁…P₃,
//! q_au — vanishes). Base points on a circle of radius r_b, platform points on a circle of
//! radius r_p (the thesis prints "cos" for both coordinates; the points are on circles):
//!
//! ```text
//!   α_i = iπ/3,   b_i = r_b (cos α_i, sin α_i, 0)                       i = 1..6
//!   β_i = α_i + ψ,  p_i = r_p (cos β_i, sin β_i, 0)   (platform frame, origin at the pivot)
//!   pivot c = (0, 0, h);  strut i runs from b_i to c + R(θ) p_i
//!   s_i(θ) = c + R(θ) p_i − b_i,   l_i(θ) = |s_i(θ)|,   d_i = s_i/l_i   (unit)
//! ```
//!
//! with r_b = 0.30 m, r_p = 0.15 m (thesis §5.5.1), twist ψ = π/3 and height
//! h = √2 r_b sin ψ = 0.3674 m (our choices, see below). At home every strut has length
//! `l₀ = √(r_p² + r_b² − 2 r_p r_b cos ψ + h²)` = 0.45 m.
//!
//! Why a twist: with ψ = 0 (base point i joined to the thesis's platform point i, at the same
//! angle) every strut lies in a vertical plane through the axis, so no strut force has a
//! moment about z and E has rank 2. With ψ = π/3 strut i ends at the thesis's platform point
//! i + 1: the thesis's points are kept, and every strut leans the same way around the axis.
//!
//! # Strut Jacobian E
//!
//! With R(θ) = exp(\[θ\]×) (rotation vector) and angular velocity ω = T(θ) θ̇, T(0) = I:
//! `l̇_i = d_iᵀ(ω × R p_i) = (R p_i × d_i)ᵀ ω`, so at home `E = ∂l/∂θ` has rows
//! `e_iᵀ = (p_i × d_i)ᵀ`:
//!
//! ```text
//!   e_i = (1/l₀) ( h r_p sin β_i,  −h r_p cos β_i,  r_p r_b sin ψ )
//!   EᵀE = diag(3 h² r_p²,  3 h² r_p²,  6 r_p² r_b² sin²ψ) / l₀²
//! ```
//!
//! (the cross terms vanish since Σ sin β_i = Σ cos β_i = Σ sin β_i cos β_i = 0). Singular
//! values `σ_x = σ_y = √3 h r_p / l₀`, `σ_z = √6 r_p r_b sin ψ / l₀`. The height is chosen to
//! make E isotropic, `σ_x = σ_y = σ_z` ⇔ `h = √2 r_b sin ψ`, which gives σ = √2 r_p = 0.2121 m
//! (condition number 1). The six rows are one vector rotated by multiples of π/3 about z, so
//! any three rows are independent (their tips are distinct points of a circle at one height,
//! never collinear with the axis): every pattern of up to three failed struts keeps rank 3
//! (42 patterns).
//!
//! The thesis's printed direction vectors `d` are not unit vectors and two of them coincide;
//! they are not used. Ours are `d_i = s_i(0)/l₀`.
//!
//! # Dynamics (eq. 5.5 with a fixed base, linearized about the home pose)
//!
//! The thesis's reference `5 sin 0.2t` rad on each axis (±286°) is meaningless for the nonlinear
//! kinematics (the struts would pass through the base); it only makes sense for the model
//! linearized about the home pose, which is what the thesis's constant `d` imply and what is
//! simulated here: E, d_i constant, `l − l₀ = E θ`. Each strut's moving mass m_s slides along
//! its axis (eq. 5.1: only the axial component `d_iᵀ p̈_si = l̈_i` carries inertia), spring k and
//! damper b along the axis, relaxed length `l_r = l₀`. Energies and losses:
//!
//! ```text
//!   T = ½ θ̇ᵀ I_p θ̇ + ½ l̇ᵀ M_s l̇ = ½ θ̇ᵀ D θ̇,          D = I_p + Eᵀ M_s E
//!   V = ½ (l − l₀)ᵀ K (l − l₀) + Σ m_s g d_i,z (l_i − l₀) = ½ θᵀ K_θ θ + Gᵀ θ
//!   K_θ = Eᵀ K E,   G = Eᵀ M_s g_u,   g_u,i = g d_i,z   (strut weight along its axis)
//!   dissipation  P_b = l̇ᵀ B l̇ = θ̇ᵀ B_θ θ̇,              B_θ = Eᵀ B E
//!   input power  P_u = l̇ᵀ u = θ̇ᵀ Eᵀ u                   (u = f_m, the motor forces)
//! ```
//!
//! so `D θ̈ + B_θ θ̇ + K_θ θ + G = Eᵀ u` and `d/dt (T + V) = θ̇ᵀ Eᵀ u − θ̇ᵀ B_θ θ̇`. D is constant,
//! so the Coriolis matrix is `C = 0` and `Ḋ − 2C = 0` (skew). The thesis's "C" of eq. 5.5,
//! `C_p + EᵀBE + …`, lumps the damping `EᵀBE` in with the Coriolis terms; `Ḋ − 2(C + B_θ) =
//! −2B_θ` is symmetric negative definite, not skew — damping is a loss, not a gyroscopic term,
//! and the skew test is about the Coriolis part alone. The rigid-body gyroscopic term `C_p θ̇`
//! and `EᵀM_sJ̇Rᵀ` are second order in (θ, θ̇) and drop out of the linearization.
//!
//! Gravity: the pivot is at the platform's centre of mass (M_p = 40 kg with the payload, a
//! balanced pointing mount), so the platform's weight has no moment about the pivot and only
//! loads it — consistent with the thesis's eq. 5.3, which has no platform gravity term. The
//! struts' weight stays: `G = Eᵀ M_s g_u`. Because every strut leans the same way around the
//! axis, the horizontal parts cancel and `G = (0, 0, 6 m_s g (h/l₀) r_p r_b sin ψ / l₀)`
//! = (0, 0, 12.49 N·m): each strut holds its own weight, `m_s g d_i,z` = 24.0 N, at home.
//!
//! # Backstepping form (eq. 5.6–5.8)
//!
//! ```text
//!   x₁ = θ,  x₂ = θ̇,   ẋ₁ = f x₂ with f = I,   ẋ₂ = g₁ + g₂ u
//!   g₁ = −D⁻¹ (B_θ x₂ + K_θ x₁ + G),   g₂ = D⁻¹ Eᵀ   (3 × 6, constant)
//! ```
//!
//! With thesis values (I_p of §5.5.1, m_s = 3 kg, k = b = 1): `EᵀM_sE = 0.135 I`,
//! `K_θ = B_θ = 0.045 I`.

use super::{BacksteppingModel, PhysicalUnits, Plant, PlantError};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x6, Matrix6x3, Rotation3, SMatrix, Vector3, Vector6};

/// The physical parameters of the hexapod (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct HexapodParams {
    /// moving mass of each strut, kg
    pub m_s: f64,
    /// strut spring constant, N/m
    pub k: f64,
    /// strut damping constant, N·s/m
    pub b: f64,
    /// platform inertia about the pivot (symmetric), kg·m²
    pub i_p: Matrix3<f64>,
    /// base circle radius, m
    pub r_base: f64,
    /// platform circle radius, m
    pub r_platform: f64,
    /// pivot height above the base plane, m
    pub height: f64,
    /// angle from a strut's base point to its platform point about the axis, rad
    pub twist: f64,
    /// gravitational acceleration, m/s²
    pub g: f64,
}

impl HexapodParams {
    /// The height that makes E isotropic for the given radii and twist: `√2 r_b sin ψ`.
    pub fn isotropic_height(r_base: f64, twist: f64) -> f64 {
        std::f64::consts::SQRT_2 * r_base * twist.sin()
    }
}

impl Default for HexapodParams {
    /// Thesis §5.5.1: struts 3 kg, k = b = 1, I_p as printed, r_b = 0.30 m, r_p = 0.15 m;
    /// twist π/3 and the isotropic height (our choices); g = 9.81 m/s².
    fn default() -> Self {
        let twist = std::f64::consts::FRAC_PI_3;
        Self {
            m_s: 3.0,
            k: 1.0,
            b: 1.0,
            i_p: Matrix3::new(0.05, 0.003, 0.004, 0.003, 0.04, 0.003, 0.004, 0.003, 0.1),
            r_base: 0.30,
            r_platform: 0.15,
            height: Self::isotropic_height(0.30, twist),
            twist,
            g: 9.81,
        }
    }
}

/// The linearized hexapod with its constant matrices precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct HexapodCh5 {
    params: HexapodParams,
    base: [Vector3<f64>; 6],
    platform: [Vector3<f64>; 6],
    /// unit strut directions at home
    dirs: [Vector3<f64>; 6],
    l0: Vector6<f64>,
    e: Matrix6x3<f64>,
    d: Matrix3<f64>,
    d_inv: Matrix3<f64>,
    damping: Matrix3<f64>,
    stiffness: Matrix3<f64>,
    gravity: Vector3<f64>,
    g2: Matrix3x6<f64>,
}

/// Relative size below which E counts as rank deficient (smallest over largest singular value).
const RANK_TOL: f64 = 1e-6;

impl HexapodCh5 {
    /// The hexapod with these parameters; `Err` names the first parameter that is out of range
    /// or a geometry whose strut Jacobian E is rank deficient.
    pub fn new(params: HexapodParams) -> Result<Self, PlantError> {
        let p = &params;
        let positive = [
            ("m_s", p.m_s),
            ("r_base", p.r_base),
            ("r_platform", p.r_platform),
            ("height", p.height),
            ("g", p.g),
        ];
        for (name, value) in positive {
            if !(value > 0.0 && value.is_finite()) {
                return Err(PlantError::InvalidParameter {
                    name: name.into(),
                    value,
                    expected: "a positive finite number".into(),
                });
            }
        }
        for (name, value) in [("k", p.k), ("b", p.b)] {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(PlantError::InvalidParameter {
                    name: name.into(),
                    value,
                    expected: "a non-negative finite number".into(),
                });
            }
        }
        if !p.twist.is_finite() {
            return Err(PlantError::InvalidParameter {
                name: "twist".into(),
                value: p.twist,
                expected: "a finite angle in rad".into(),
            });
        }
        if (p.i_p - p.i_p.transpose()).amax() > 1e-12 * p.i_p.amax() || p.i_p.iter().any(|v| !v.is_finite()) {
            return Err(PlantError::InvalidParameter {
                name: "i_p".into(),
                value: (p.i_p - p.i_p.transpose()).amax(),
                expected: "a symmetric 3×3 inertia matrix (the value is its largest asymmetry)".into(),
            });
        }
        let ev_min = p.i_p.symmetric_eigenvalues().min();
        if !(ev_min > 0.0) {
            return Err(PlantError::InvalidParameter {
                name: "i_p".into(),
                value: ev_min,
                expected: "a positive definite inertia (the value is its smallest eigenvalue)".into(),
            });
        }
        let mut base = [Vector3::zeros(); 6];
        let mut platform = [Vector3::zeros(); 6];
        for i in 0..6 {
            let alpha = (i + 1) as f64 * std::f64::consts::FRAC_PI_3;
            let beta = alpha + p.twist;
            base[i] = Vector3::new(p.r_base * alpha.cos(), p.r_base * alpha.sin(), 0.0);
            platform[i] = Vector3::new(p.r_platform * beta.cos(), p.r_platform * beta.sin(), 0.0);
        }
        let pivot = Vector3::new(0.0, 0.0, p.height);
        let mut dirs = [Vector3::zeros(); 6];
        let mut l0 = Vector6::zeros();
        let mut e = Matrix6x3::zeros();
        for i in 0..6 {
            let s = pivot + platform[i] - base[i];
            l0[i] = s.norm();
            dirs[i] = s / l0[i];
            let row = platform[i].cross(&dirs[i]);
            for c in 0..3 {
                e[(i, c)] = row[c];
            }
        }
        let sv = e.singular_values();
        if sv.min() <= RANK_TOL * sv.max() {
            return Err(PlantError::Singular(format!(
                "strut Jacobian E has rank < 3 at the home pose (singular values {:.3e}, {:.3e}, {:.3e}): the struts cannot turn the platform about every axis",
                sv[0], sv[1], sv[2]
            )));
        }
        let ete = e.transpose() * e;
        let d = p.i_p + ete * p.m_s;
        let d_inv = d.cholesky().expect("I_p + EᵀM_sE is positive definite").inverse();
        let damping = ete * p.b;
        let stiffness = ete * p.k;
        let gu = Vector6::from_fn(|i, _| p.g * dirs[i].z);
        let gravity = e.transpose() * gu * p.m_s;
        let g2 = d_inv * e.transpose();
        Ok(Self {
            params,
            base,
            platform,
            dirs,
            l0,
            e,
            d,
            d_inv,
            damping,
            stiffness,
            gravity,
            g2,
        })
    }

    /// The physical parameters it was built from.
    pub fn params(&self) -> &HexapodParams {
        &self.params
    }
    /// Strut Jacobian at home, `l̇ = E θ̇` (6 × 3).
    pub fn strut_jacobian(&self) -> Matrix6x3<f64> {
        self.e
    }
    /// Inertia `D = I_p + Eᵀ M_s E`.
    pub fn inertia(&self) -> Matrix3<f64> {
        self.d
    }
    /// Coriolis matrix of the linearized model: zero (D is constant).
    pub fn coriolis(&self, _x2: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::zeros()
    }
    /// Damping `B_θ = Eᵀ B E` (a loss, not part of C).
    pub fn damping(&self) -> Matrix3<f64> {
        self.damping
    }
    /// Stiffness `K_θ = Eᵀ K E`.
    pub fn stiffness(&self) -> Matrix3<f64> {
        self.stiffness
    }
    /// Strut gravity `G = Eᵀ M_s g_u`.
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }
    /// Unit strut directions at home.
    pub fn directions(&self) -> [Vector3<f64>; 6] {
        self.dirs
    }
    /// Strut lengths at home.
    pub fn home_lengths(&self) -> Vector6<f64> {
        self.l0
    }
    /// Base and platform attachment points (platform points in the platform frame).
    pub fn attachment_points(&self) -> ([Vector3<f64>; 6], [Vector3<f64>; 6]) {
        (self.base, self.platform)
    }
    /// The *nonlinear* strut lengths `l_i(θ) = |c + exp([θ]×) p_i − b_i|` (not used by the
    /// linearized dynamics; E is their Jacobian at θ = 0).
    pub fn strut_lengths(&self, theta: &Vector3<f64>) -> Vector6<f64> {
        let r = Rotation3::from_scaled_axis(*theta);
        let pivot = Vector3::new(0.0, 0.0, self.params.height);
        Vector6::from_fn(|i, _| (pivot + r * self.platform[i] - self.base[i]).norm())
    }
    /// Power lost in the strut dampers, `θ̇ᵀ B_θ θ̇`.
    pub fn dissipation(&self, x: &DVector<f64>) -> f64 {
        let v = Vector3::new(x[3], x[4], x[5]);
        v.dot(&(self.damping * v))
    }
    fn unpack(x: &DVector<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]))
    }
    fn strut_force(&self, tau: &DVector<f64>) -> Vector3<f64> {
        let u = Vector6::from_fn(|i, _| tau[i]);
        self.e.transpose() * u
    }
    /// Everything but the input on the right-hand side: `B_θ θ̇ + K_θ θ + G`.
    fn passive(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        self.damping * qd + self.stiffness * q + self.gravity
    }
}

impl Default for HexapodCh5 {
    fn default() -> Self {
        Self::new(HexapodParams::default()).expect("the default geometry has a full-rank E")
    }
}

impl Plant for HexapodCh5 {
    fn name(&self) -> &'static str {
        "hexapod_ch5"
    }
    fn state_dim(&self) -> usize {
        6
    }
    fn n_outputs(&self) -> usize {
        3
    }
    fn n_actuators(&self) -> usize {
        6
    }
    fn output_names(&self) -> Vec<String> {
        vec!["theta_x".into(), "theta_y".into(), "theta_z".into()]
    }
    fn physical_units(&self) -> PhysicalUnits {
        PhysicalUnits {
            outputs: &["rad", "rad", "rad"],
            effort: "N",
        }
    }
    fn derivative(&self, x: &DVector<f64>, tau: &DVector<f64>, dx: &mut DVector<f64>) {
        let (q, qd) = Self::unpack(x);
        let acc = self.d_inv * (self.strut_force(tau) - self.passive(&q, &qd));
        for i in 0..3 {
            dx[i] = qd[i];
            dx[3 + i] = acc[i];
        }
    }
    fn output(&self, x: &DVector<f64>, y: &mut DVector<f64>) {
        for i in 0..3 {
            y[i] = x[i];
        }
    }
    fn input_matrix(&self, x: &DVector<f64>, b: &mut DMatrix<f64>) {
        BacksteppingModel::g2(self, x, b)
    }
    /// `T + V` with the spring energy and the struts' weight in V (the dampers are the loss).
    fn energy(&self, x: &DVector<f64>) -> f64 {
        let (q, qd) = Self::unpack(x);
        0.5 * qd.dot(&(self.d * qd)) + 0.5 * q.dot(&(self.stiffness * q)) + self.gravity.dot(&q)
    }
    fn input_power(&self, x: &DVector<f64>, tau: &DVector<f64>) -> f64 {
        let (_, qd) = Self::unpack(x);
        qd.dot(&self.strut_force(tau))
    }
    fn initial_state(&self, y0: &[f64], ydot0: &[f64]) -> Result<DVector<f64>, PlantError> {
        if y0.len() != 3 || ydot0.len() != 3 {
            return Err(PlantError::InvalidInitial(
                "hexapod_ch5 has 3 outputs (theta_x, theta_y, theta_z)".into(),
            ));
        }
        Ok(DVector::from_iterator(6, y0.iter().chain(ydot0.iter()).copied()))
    }
    fn as_backstepping(&self) -> Option<&dyn BacksteppingModel> {
        Some(self)
    }
}

impl BacksteppingModel for HexapodCh5 {
    fn n(&self) -> usize {
        3
    }
    fn m(&self) -> usize {
        6
    }
    fn split(&self, x: &DVector<f64>, x1: &mut DVector<f64>, x2: &mut DVector<f64>) {
        for i in 0..3 {
            x1[i] = x[i];
            x2[i] = x[3 + i];
        }
    }
    fn f(&self, _x1: &DVector<f64>, f: &mut DMatrix<f64>) {
        f.fill_with_identity();
    }
    fn f_inv(&self, _x1: &DVector<f64>, f_inv: &mut DMatrix<f64>) {
        f_inv.fill_with_identity();
    }
    fn f_inv_dot(&self, _x1: &DVector<f64>, _x2: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.fill(0.0);
    }
    fn g1(&self, x: &DVector<f64>, g1: &mut DVector<f64>) {
        let (q, qd) = Self::unpack(x);
        let v: Vector3<f64> = -(self.d_inv * self.passive(&q, &qd));
        for i in 0..3 {
            g1[i] = v[i];
        }
    }
    fn g2(&self, _x: &DVector<f64>, g2: &mut DMatrix<f64>) {
        let m: &SMatrix<f64, 3, 6> = &self.g2;
        for r in 0..3 {
            for c in 0..6 {
                g2[(r, c)] = m[(r, c)];
            }
        }
    }
}
