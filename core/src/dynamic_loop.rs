//! The adaptive dynamic formation controller of docs/theory.md section 4 (paper Section 5) in
//! closed loop with the true dynamic model (29).
//!
//! State layout: per robot `[x, y, θ, s, v, ω, Θ̂₁ … Θ̂₆]` (12 entries), then `s₀`.
//! The kinematic law (12)/(18) becomes the virtual control α (30); the torque law
//! (34) uses the estimates Θ̂, adapted by `dΘ̂/dt = Γ proj(Φᵀ ν_e, Θ̂)` (35).

use nalgebra::{Matrix2, Matrix2x6, Matrix6, Vector2, Vector6};

use crate::closed_loop::RobotEval;
use crate::controller::{kinematic_command, phi, sinc};
use crate::dynamics::{BodyModel, WheelParameters};
use crate::errors::NumericalFailure;
use crate::formation::{Formation, Pose};
use crate::projection::ProjectionBounds;
use crate::quantities::{PathQuantities, PathRates};
use crate::tracking::TrackingError;

/// State entries per robot in the dynamic loop.
pub const DYNAMIC_ROBOT_STATES: usize = 12;

/// The dynamic data of one robot: its true plant and its adaptive controller.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDynamics {
    /// The true wheel-level parameters of the robot.
    pub wheel: WheelParameters,
    /// The true body model (29), `wheel.body_model()`, which the simulated plant uses.
    pub plant: BodyModel,
    /// The controller's B̄ (r and b are known exactly: B̄ is not adapted).
    pub b_bar: Matrix2<f64>,
    /// `K1 ≻ 0` of (34), diagonal in the language.
    pub k1: Matrix2<f64>,
    /// The adaptation gain `Γ ≻ 0` of (35).
    pub gain: Matrix6<f64>,
    /// Per-parameter projection bounds (centre, radius, layer), in the order of Θ.
    pub bounds: [ProjectionBounds; 6],
    /// The initial estimate Θ̂(0).
    pub initial_estimate: Vector6<f64>,
    /// The initial body velocity ν(0) = (v, ω).
    pub nu0: Vector2<f64>,
}

impl RobotDynamics {
    /// `proj(π, Θ̂)`, component-wise (section 5).
    pub fn project(&self, pi: &Vector6<f64>, estimate: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|j, _| self.bounds[j].project(pi[j], estimate[j]))
    }
}

/// Sinc's derivative `(θ cos θ − sin θ) / θ²`, stable near 0 (`−θ/3 + θ³/30`).
#[inline]
pub fn sinc_prime(theta: f64) -> f64 {
    let t2 = theta * theta;
    if t2 < 1e-6 {
        theta * (-1.0 / 3.0 + t2 / 30.0)
    } else {
        (theta * theta.cos() - theta.sin()) / t2
    }
}

/// The regressor Φ of section 4, so that `ΦΘ = −C̄ν − D̄α − M̄α̇`:
/// `[[ω², −α̇_v, 0, −α_v, −α_ω, 0], [−ωv, 0, −α̇_ω, 0, −α_v, −α_ω]]`.
#[inline]
pub fn regressor(nu: Vector2<f64>, alpha: Vector2<f64>, alpha_dot: Vector2<f64>) -> Matrix2x6<f64> {
    let (v, w) = (nu.x, nu.y);
    Matrix2x6::new(
        w * w,
        -alpha_dot.x,
        0.0,
        -alpha.x,
        -alpha.y,
        0.0, //
        -w * v,
        0.0,
        -alpha_dot.y,
        0.0,
        -alpha.x,
        -alpha.y,
    )
}

/// Everything the dynamic loop computes for one robot.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DynamicRobotEval {
    /// The kinematic quantities; `command` holds the virtual control α (30).
    pub kinematic: RobotEval,
    /// v̄_d', ω̄_d'.
    pub rates: Option<PathRates>,
    /// Measured body velocity ν.
    pub nu: Vector2<f64>,
    /// `ν_e = ν − α`.
    pub nu_e: Vector2<f64>,
    /// `(ẋ_e, ẏ_e, θ̇_e)` of (8) with the actual ν and ṡᵢ.
    pub error_rates: [f64; 3],
    /// α̇, exact along the closed loop.
    pub alpha_dot: Vector2<f64>,
    /// Φ.
    pub regressor: Matrix2x6<f64>,
    /// Θ̂.
    pub estimate: Vector6<f64>,
    /// Wheel torques τ = (τ_R, τ_L) of (34).
    pub tau: Vector2<f64>,
    /// ν̇ from the true model (29).
    pub nu_dot: Vector2<f64>,
    /// dΘ̂/dt of (35).
    pub estimate_dot: Vector6<f64>,
}

/// Shared quantities of one dynamic evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DynamicShared {
    /// Time t.
    pub t: f64,
    /// ω₀(t), ω₀'(t).
    pub omega0: [f64; 2],
    /// Q of (20).
    pub quadratic_form: f64,
    /// dQ/dt along the loop.
    pub quadratic_form_dot: f64,
    /// ṡ₀ (20).
    pub s0_dot: f64,
    /// s̈₀, the exact time derivative of (20).
    pub s0_ddot: f64,
}

/// The dynamic closed loop with scratch space.
#[derive(Debug)]
pub struct DynamicLoop<'a> {
    formation: &'a Formation,
    dynamics: &'a [RobotDynamics],
    gain_inverse: Vec<Matrix6<f64>>,
    robots: Vec<DynamicRobotEval>,
    shared: DynamicShared,
    /// Each robot's parts of the shared values `(·, qᵢ, q̇ᵢ)` of the last evaluation
    /// ([`crate::dynamic_loop_jacobian`]).
    parts: Vec<[f64; SHARED]>,
}

/// The shared values through which the robots of the dynamic loop see one another:
/// `(s₀, Q, Q̇)` ([`crate::dynamic_loop_jacobian`]).
pub const SHARED: usize = 3;

/// The pose of robot `i` in a dynamic state.
#[inline]
pub fn dynamic_pose(y: &[f64], i: usize) -> Pose {
    let b = DYNAMIC_ROBOT_STATES * i;
    Pose { x: y[b], y: y[b + 1], theta: y[b + 2] }
}

impl<'a> DynamicLoop<'a> {
    /// A dynamic loop; `dynamics` has one entry per robot of `formation`.
    pub fn new(formation: &'a Formation, dynamics: &'a [RobotDynamics]) -> Self {
        assert_eq!(formation.robots.len(), dynamics.len(), "one RobotDynamics per robot");
        DynamicLoop {
            formation,
            dynamics,
            gain_inverse: dynamics
                .iter()
                .map(|d| d.gain.try_inverse().unwrap_or_else(Matrix6::zeros))
                .collect(),
            robots: vec![DynamicRobotEval::default(); dynamics.len()],
            shared: DynamicShared::default(),
            parts: vec![[0.0; SHARED]; dynamics.len()],
        }
    }

    /// Length of the state vector.
    pub fn state_len(&self) -> usize {
        DYNAMIC_ROBOT_STATES * self.dynamics.len() + 1
    }

    /// The initial state: start poses and parameters, ν(0), Θ̂(0), s₀(0).
    pub fn initial_state(&self) -> Vec<f64> {
        let mut y = Vec::with_capacity(self.state_len());
        for (r, d) in self.formation.robots.iter().zip(self.dynamics) {
            y.extend_from_slice(&[r.start.x, r.start.y, r.start.theta, r.s_start, d.nu0.x, d.nu0.y]);
            y.extend(d.initial_estimate.iter());
        }
        y.push(self.formation.sync.s0_start);
        y
    }

    /// Per-robot results of the last evaluation.
    pub fn robots(&self) -> &[DynamicRobotEval] {
        &self.robots
    }

    /// Shared results of the last evaluation.
    pub fn shared(&self) -> &DynamicShared {
        &self.shared
    }

    /// The formation.
    pub fn formation(&self) -> &'a Formation {
        self.formation
    }

    /// The robots' dynamic data.
    pub fn dynamics(&self) -> &'a [RobotDynamics] {
        self.dynamics
    }

    /// Evaluates the whole loop at `(t, y)`, in three O(N) passes: path and errors
    /// (and Q); α, φ, ṡᵢ and the error rates (and Q̇); then s̈₀, α̇, Φ, τ, ν̇, dΘ̂/dt.
    pub fn evaluate(&mut self, t: f64, y: &[f64]) -> Result<(), NumericalFailure> {
        self.evaluate_with(t, y, None)
    }

    /// [`DynamicLoop::evaluate`] with the shared values `(s₀, Q, Q̇)` held at `frozen`
    /// where given: every robot then sees only its own state (the Jacobian's blocks).
    /// Each robot's parts `qᵢ`, `q̇ᵢ` are computed from its own state and the shared
    /// values used, and kept for [`crate::dynamic_loop_jacobian`].
    pub(crate) fn evaluate_with(
        &mut self,
        t: f64,
        y: &[f64],
        frozen: Option<&[f64; SHARED]>,
    ) -> Result<(), NumericalFailure> {
        let f = self.formation;
        let sync = &f.sync;
        let w = sync.weights;
        let s0 = frozen.map_or(y[y.len() - 1], |v| v[0]);
        let mut d = [Vector2::zeros(); 4];
        let mut q_form = 0.0;
        for (i, ((robot, ev), part)) in
            f.robots.iter().zip(self.robots.iter_mut()).zip(self.parts.iter_mut()).enumerate()
        {
            let b = DYNAMIC_ROBOT_STATES * i;
            let s = y[b + 3];
            robot.path.eval_into(s, &mut d);
            let q = PathQuantities::from_derivatives(&d);
            let e = TrackingError::new(&dynamic_pose(y, i), q.position, q.theta_d);
            part[1] = w.gx * e.xe * e.xe + w.gy * e.ye * e.ye + w.gtheta * e.thetae * e.thetae;
            q_form += part[1];
            ev.kinematic.quantities = q;
            ev.kinematic.error = e;
            ev.kinematic.sigma = s - s0;
            ev.rates = Some(PathRates::from_derivatives(&d));
            ev.nu = Vector2::new(y[b + 4], y[b + 5]);
            ev.estimate = Vector6::from_column_slice(&y[b + 6..b + 12]);
        }
        let q_form = frozen.map_or(q_form, |v| v[1]);
        let mut om = [0.0; 2];
        sync.omega0.eval_into(t, &mut om);
        let ramp = sync.ramp(t);
        let tanh_q = q_form.tanh();
        let s0_dot = sync.centre_rate(t, om[0], q_form); // (20)
        let mut q_dot = 0.0;
        for ((robot, ev), part) in f.robots.iter().zip(self.robots.iter_mut()).zip(self.parts.iter_mut()) {
            let g = &robot.gains;
            let k = &mut ev.kinematic;
            k.command = kinematic_command(&k.error, &k.quantities, g, s0_dot); // α (30)
            k.phi = phi(&k.error, &k.quantities, g.gamma, k.sigma); // (18)
            k.s_dot = sync.path_rate(k.phi, s0_dot); // (22)
            let (e, q) = (&k.error, &k.quantities);
            let (sn, cs) = e.thetae.sin_cos();
            // (8) with the actual ν and v_d = v̄_d ṡᵢ, ω_d = ω̄_d ṡᵢ.
            let xe_dot = ev.nu.x - q.v_bar * k.s_dot * cs + e.ye * ev.nu.y;
            let ye_dot = q.v_bar * k.s_dot * sn - e.xe * ev.nu.y;
            let th_dot = ev.nu.y - q.omega_bar * k.s_dot;
            ev.error_rates = [xe_dot, ye_dot, th_dot];
            part[2] = 2.0 * (w.gx * e.xe * xe_dot + w.gy * e.ye * ye_dot + w.gtheta * e.thetae * th_dot);
            q_dot += part[2];
        }
        let q_dot = frozen.map_or(q_dot, |v| v[2]);
        // d/dt of (20): ω₀' R T + ω₀ R' T − ω₀ R κ3 sech²(Q) Q̇, R = 1 − κ1 e^{−κ2 t}, T = 1 − κ3 tanh Q.
        let ramp_dot = sync.kappa1 * sync.kappa2 * (-sync.kappa2 * t).exp();
        let tq = 1.0 - sync.kappa3 * tanh_q;
        let s0_ddot = om[1] * ramp * tq + om[0] * ramp_dot * tq
            - om[0] * ramp * sync.kappa3 * (1.0 - tanh_q * tanh_q) * q_dot;
        self.shared = DynamicShared {
            t,
            omega0: om,
            quadratic_form: q_form,
            quadratic_form_dot: q_dot,
            s0_dot,
            s0_ddot,
        };
        let mut all_finite = s0_ddot.is_finite();
        for ((robot, ev), dynm) in f.robots.iter().zip(self.robots.iter_mut()).zip(self.dynamics) {
            let g = &robot.gains;
            let k = &ev.kinematic;
            let (e, q) = (&k.error, &k.quantities);
            let rates = ev.rates.unwrap_or(PathRates { v_bar_prime: 0.0, omega_bar_prime: 0.0 });
            let [xe_dot, ye_dot, th_dot] = ev.error_rates;
            let (sn, cs) = e.thetae.sin_cos();
            let (vb, wb, sd) = (q.v_bar, q.omega_bar, k.s_dot);
            let sc = sinc(e.thetae);
            // α̇_v = d/dt (−k1 x_e + v̄_d ϖ cos θ_e)
            let av_dot = -g.k1 * xe_dot + rates.v_bar_prime * sd * s0_dot * cs + vb * s0_ddot * cs
                - vb * s0_dot * sn * th_dot;
            // α̇_ω = d/dt (−k2 θ_e − y_e v̄_d ϖ sinc θ_e + ω̄_d ϖ)
            let aw_dot = -g.k2 * th_dot
                - ye_dot * vb * s0_dot * sc
                - e.ye * rates.v_bar_prime * sd * s0_dot * sc
                - e.ye * vb * s0_ddot * sc
                - e.ye * vb * s0_dot * sinc_prime(e.thetae) * th_dot
                + rates.omega_bar_prime * sd * s0_dot
                + wb * s0_ddot;
            let alpha = Vector2::new(k.command.v, k.command.omega);
            ev.alpha_dot = Vector2::new(av_dot, aw_dot);
            ev.nu_e = ev.nu - alpha;
            ev.regressor = regressor(ev.nu, alpha, ev.alpha_dot);
            // (34): τ = B̄⁻¹ (−K1 ν_e − Φ Θ̂ − (x_e, θ_e)ᵀ)
            let rhs = -dynm.k1 * ev.nu_e - ev.regressor * ev.estimate - Vector2::new(e.xe, e.thetae);
            ev.tau = dynm.b_bar.lu().solve(&rhs).unwrap_or_else(|| Vector2::repeat(f64::NAN));
            ev.nu_dot = dynm.plant.acceleration(ev.nu, ev.tau); // (29), true parameters
                                                                // (35): dΘ̂/dt = Γ proj(Φᵀ ν_e, Θ̂)
            let pi = ev.regressor.transpose() * ev.nu_e;
            ev.estimate_dot = dynm.gain * dynm.project(&pi, &ev.estimate);
            all_finite &= (ev.nu_dot.sum() + ev.estimate_dot.sum() + k.s_dot).is_finite();
        }
        if all_finite {
            Ok(())
        } else {
            Err(self.diagnose(t))
        }
    }

    fn diagnose(&self, t: f64) -> NumericalFailure {
        for (robot, ev) in self.formation.robots.iter().zip(&self.robots) {
            let k = &ev.kinematic;
            let checks: [(&str, f64); 10] = [
                ("desired position ξ", k.quantities.position.sum()),
                ("turn rate per unit parameter ω̄_d", k.quantities.omega_bar),
                ("tracking error x_e", k.error.xe),
                ("tracking error y_e", k.error.ye),
                ("virtual control α", k.command.v + k.command.omega),
                ("path-parameter rate ṡᵢ", k.s_dot),
                ("virtual control rate α̇", ev.alpha_dot.sum()),
                ("wheel torque τ", ev.tau.sum()),
                ("acceleration ν̇", ev.nu_dot.sum()),
                ("parameter estimate rate dΘ̂/dt", ev.estimate_dot.sum()),
            ];
            if let Some((name, _)) = checks.iter().find(|(_, v)| !v.is_finite()) {
                return NumericalFailure::NonFinite {
                    robot: robot.name.clone(),
                    t,
                    quantity: name.to_string(),
                };
            }
        }
        NumericalFailure::NonFinite {
            robot: "formation".into(),
            t,
            quantity: "centre acceleration s̈₀".into(),
        }
    }

    /// The vector field of the dynamic loop.
    pub fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        self.evaluate(t, y)?;
        self.write_rates(y, dy);
        Ok(())
    }

    /// Each robot's parts `(·, qᵢ, q̇ᵢ)` of the shared values at the last evaluation.
    pub(crate) fn parts(&self) -> &[[f64; SHARED]] {
        &self.parts
    }

    /// Writes the rates of the last evaluation (at `y`) into `dy`: (1), (22), (29),
    /// (35) per robot, (20) last.
    pub(crate) fn write_rates(&self, y: &[f64], dy: &mut [f64]) {
        for (i, ev) in self.robots.iter().enumerate() {
            let b = DYNAMIC_ROBOT_STATES * i;
            let (sn, cs) = y[b + 2].sin_cos();
            dy[b] = ev.nu.x * cs; // (1)
            dy[b + 1] = ev.nu.x * sn;
            dy[b + 2] = ev.nu.y;
            dy[b + 3] = ev.kinematic.s_dot; // (22)
            dy[b + 4] = ev.nu_dot.x; // (29)
            dy[b + 5] = ev.nu_dot.y;
            dy[b + 6..b + 12].copy_from_slice(ev.estimate_dot.as_slice()); // (35)
        }
        let last = dy.len() - 1;
        dy[last] = self.shared.s0_dot; // (20)
    }

    /// V (14) at the last evaluated state.
    pub fn lyapunov(&self) -> f64 {
        0.5 * self
            .formation
            .robots
            .iter()
            .zip(&self.robots)
            .map(|(r, ev)| {
                let k = &ev.kinematic;
                k.error.norm_squared() + r.gains.gamma * k.sigma * k.sigma
            })
            .sum::<f64>()
    }

    /// V₂ (33): `V + ½ Σ (ν_eᵀ M̄ ν_e + Θ̃ᵀ Γ⁻¹ Θ̃)`, `Θ̃ = Θ − Θ̂`, with the true M̄ and Θ.
    pub fn lyapunov2(&self) -> f64 {
        let extra: f64 = self
            .robots
            .iter()
            .zip(self.dynamics)
            .zip(&self.gain_inverse)
            .map(|((ev, d), gi)| {
                let err = d.plant.theta() - ev.estimate;
                (ev.nu_e.transpose() * d.plant.m_bar * ev.nu_e)[0] + (err.transpose() * gi * err)[0]
            })
            .sum();
        self.lyapunov() + 0.5 * extra
    }

    /// The right-hand side of (19) plus the coupling terms of the dynamic case:
    /// `−Σ (k1 x_e² + k2 θ_e² + ε_ω φ tanh φ) + Σ (x_e ν_ev + θ_e ν_eω)`.
    pub fn lyapunov_rate_kinematic(&self) -> f64 {
        let eps = self.formation.sync.eps_omega;
        self.formation
            .robots
            .iter()
            .zip(&self.robots)
            .map(|(r, ev)| {
                let k = &ev.kinematic;
                let e = &k.error;
                -(r.gains.k1 * e.xe * e.xe + r.gains.k2 * e.thetae * e.thetae + eps * k.phi * k.phi.tanh())
                    + e.xe * ev.nu_e.x
                    + e.thetae * ev.nu_e.y
            })
            .sum()
    }

    /// The bound of (36): `−Σ (k1 x_e² + k2 θ_e² + ε_ω φ tanh φ + ν_eᵀ (D̄ + K1) ν_e)`.
    pub fn lyapunov2_rate_bound(&self) -> f64 {
        let eps = self.formation.sync.eps_omega;
        -self
            .formation
            .robots
            .iter()
            .zip(&self.robots)
            .zip(self.dynamics)
            .map(|((r, ev), d)| {
                let k = &ev.kinematic;
                let e = &k.error;
                r.gains.k1 * e.xe * e.xe
                    + r.gains.k2 * e.thetae * e.thetae
                    + eps * k.phi * k.phi.tanh()
                    + (ev.nu_e.transpose() * (d.plant.d_bar + d.k1) * ev.nu_e)[0]
            })
            .sum::<f64>()
    }
}

impl crate::integrator::OdeSystem for DynamicLoop<'_> {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        DynamicLoop::rhs(self, t, y, dy)
    }
}
