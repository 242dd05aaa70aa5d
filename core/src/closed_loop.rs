//! The closed loop of the whole formation (docs/theory.md section 3): the state, its vector
//! field, V (14) and the right-hand side of (19).
//!
//! State layout: `[x₁, y₁, θ₁, s₁, …, x_N, y_N, θ_N, s_N, s₀]`, length `4N + 1`.
//! One evaluation is O(N): a first pass evaluates every robot's path and errors and
//! accumulates the quadratic form of (20); a second pass applies (12), (18), (22).

use nalgebra::Vector2;

use crate::controller::{kinematic_command_with_trig, phi_with_trig, KinematicCommand};
use crate::errors::NumericalFailure;
use crate::formation::{Formation, KinematicGains, Pose};
use crate::path::Path;
use crate::quantities::PathQuantities;
use crate::tracking::TrackingError;

/// Number of state entries per robot: x, y, θ, s.
pub const ROBOT_STATES: usize = 4;

/// Length of the state vector of `n` robots.
pub fn state_len(n: usize) -> usize {
    ROBOT_STATES * n + 1
}

/// The pose of robot `i` in state `y`.
#[inline]
pub fn pose(y: &[f64], i: usize) -> Pose {
    let b = ROBOT_STATES * i;
    Pose { x: y[b], y: y[b + 1], theta: y[b + 2] }
}

/// The path parameter sᵢ of robot `i` in state `y`.
#[inline]
pub fn s_param(y: &[f64], i: usize) -> f64 {
    y[ROBOT_STATES * i + 3]
}

/// The centre parameter s₀ in state `y` (the last entry).
#[inline]
pub fn s0_param(y: &[f64]) -> f64 {
    y[y.len() - 1]
}

/// Everything the loop computes for one robot at one state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotEval {
    /// θ_d, v̄_d, ω̄_d at sᵢ.
    pub quantities: PathQuantities,
    /// (x_e, y_e, θ_e) of (7).
    pub error: TrackingError,
    /// sᵢ − s₀.
    pub sigma: f64,
    /// φᵢ of (18).
    pub phi: f64,
    /// (v, ω) of (12), (18).
    pub command: KinematicCommand,
    /// ṡᵢ of (22).
    pub s_dot: f64,
}

impl Default for PathQuantities {
    fn default() -> Self {
        PathQuantities {
            position: Vector2::zeros(),
            tangent: Vector2::zeros(),
            theta_d: 0.0,
            v_bar: 0.0,
            omega_bar: 0.0,
        }
    }
}

/// The shared quantities of one evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SharedEval {
    /// Time t.
    pub t: f64,
    /// ω₀(t).
    pub omega0: f64,
    /// `Q = Σ gx x_e² + gy y_e² + gθ θ_e²`, the quadratic form of (20).
    pub quadratic_form: f64,
    /// ṡ₀ = ϖ of (20).
    pub s0_dot: f64,
}

/// A robot's path packed for the hot loop: 32 bytes instead of the robot's whole
/// record (at N = 10,000 the loop streams its per-robot data from memory), and a
/// path shared by robots at constant offsets ([`Path::split_offset`]) is one hot
/// object instead of one per robot.
#[derive(Clone, Copy, Debug)]
struct Slot<'a> {
    path: &'a dyn Path,
    /// Added to order 0 (`-0.0`, the exact additive identity, when none).
    offset: Vector2<f64>,
}

/// The robots' gains: one copy when they are all equal (the usual case), so the
/// second pass reads no per-robot gains.
#[derive(Clone, Debug)]
enum Gains {
    Uniform(KinematicGains),
    PerRobot(Vec<KinematicGains>),
}

/// The closed-loop formation with its scratch space (no allocation per evaluation).
#[derive(Debug)]
pub struct ClosedLoop<'a> {
    formation: &'a Formation,
    slots: Vec<Slot<'a>>,
    gains: Gains,
    robots: Vec<RobotEval>,
    /// `(sin θᵢ, cos θᵢ)` of the last evaluation: for (7) and again for (1).
    heading: Vec<(f64, f64)>,
    shared: SharedEval,
    evaluations: u64,
}

/// One robot's rates: the unicycle (1) `ẋ = v cos θ`, `ẏ = v sin θ`, `θ̇ = ω`, and
/// ṡᵢ of (22), into `d = [ẋ, ẏ, θ̇, ṡᵢ]`.
#[inline]
fn write_robot_rates(ev: &RobotEval, (sn, cs): (f64, f64), d: &mut [f64]) {
    d[0] = ev.command.v * cs;
    d[1] = ev.command.v * sn;
    d[2] = ev.command.omega;
    d[3] = ev.s_dot;
}

impl<'a> ClosedLoop<'a> {
    /// A closed loop over `formation`.
    pub fn new(formation: &'a Formation) -> Self {
        let slots = formation
            .robots
            .iter()
            .map(|r| {
                let (path, offset) =
                    r.path.split_offset().unwrap_or((r.path.as_ref(), Vector2::new(-0.0, -0.0)));
                Slot { path, offset }
            })
            .collect();
        let gains = match formation.robots.first() {
            Some(first) if formation.robots.iter().all(|r| r.gains == first.gains) => {
                Gains::Uniform(first.gains)
            }
            _ => Gains::PerRobot(formation.robots.iter().map(|r| r.gains).collect()),
        };
        ClosedLoop {
            formation,
            slots,
            gains,
            robots: vec![RobotEval::default(); formation.robots.len()],
            heading: vec![(0.0, 1.0); formation.robots.len()],
            shared: SharedEval::default(),
            evaluations: 0,
        }
    }

    /// The formation this loop closes.
    pub fn formation(&self) -> &'a Formation {
        self.formation
    }

    /// The initial state from the robots' start poses and parameters.
    pub fn initial_state(&self) -> Vec<f64> {
        let mut y = Vec::with_capacity(state_len(self.formation.robots.len()));
        for r in &self.formation.robots {
            y.extend_from_slice(&[r.start.x, r.start.y, r.start.theta, r.s_start]);
        }
        y.push(self.formation.sync.s0_start);
        y
    }

    /// Number of evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Evaluates every quantity of the loop at `(t, y)`; read them with
    /// [`ClosedLoop::robots`] and [`ClosedLoop::shared`].
    pub fn evaluate(&mut self, t: f64, y: &[f64]) -> Result<(), NumericalFailure> {
        self.evaluate_impl(t, y, None, None, None)
    }

    /// Like [`ClosedLoop::evaluate`], but with the centre rate ṡ₀ = ϖ of (20) frozen
    /// at `s0_dot` instead of computed from Q: every robot's rates then depend on its
    /// own state and s₀ only, so the per-robot Jacobian blocks can be formed by
    /// coloured finite differences (see [`crate::closed_loop_jacobian`]).
    pub fn evaluate_with_centre_rate(
        &mut self,
        t: f64,
        y: &[f64],
        s0_dot: f64,
    ) -> Result<(), NumericalFailure> {
        self.evaluate_impl(t, y, Some(s0_dot), None, None)
    }

    /// The vector field with ṡ₀ frozen at `s0_dot` ([`ClosedLoop::evaluate_with_centre_rate`]);
    /// `dy[last] = s0_dot`.
    pub fn rhs_with_centre_rate(
        &mut self,
        t: f64,
        y: &[f64],
        s0_dot: f64,
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        self.evaluate_impl(t, y, Some(s0_dot), None, None)?;
        self.write_rates(dy);
        Ok(())
    }

    /// [`ClosedLoop::rhs`] with each robot's path derivatives `[ξᵢ, ξᵢ', ξᵢ'']` at its
    /// sᵢ in `y` given (`paths[i]`, as [`crate::path::Path::eval_into`] writes them)
    /// instead of evaluated here: for a caller that already has them (verify's sampled
    /// claims). Everything downstream of the path values is computed as in `rhs`.
    pub fn rhs_with_path_derivatives(
        &mut self,
        t: f64,
        y: &[f64],
        paths: &[[Vector2<f64>; 3]],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        self.evaluate_impl(t, y, None, Some(paths), None)?;
        self.write_rates(dy);
        Ok(())
    }

    fn evaluate_impl(
        &mut self,
        t: f64,
        y: &[f64],
        frozen_s0_dot: Option<f64>,
        given_paths: Option<&[[Vector2<f64>; 3]]>,
        mut rates: Option<&mut [f64]>,
    ) -> Result<(), NumericalFailure> {
        let f = self.formation;
        debug_assert_eq!(y.len(), state_len(f.robots.len()));
        self.evaluations += 1;
        let s0 = s0_param(y);
        let w = f.sync.weights;
        let mut d = [Vector2::zeros(); 3];
        let mut quadratic_form = 0.0;
        for (i, ((slot, ev), heading)) in
            self.slots.iter().zip(self.robots.iter_mut()).zip(self.heading.iter_mut()).enumerate()
        {
            let s = s_param(y, i);
            match given_paths {
                Some(paths) => d = paths[i],
                None => {
                    slot.path.eval_into(s, &mut d);
                    d[0] += slot.offset;
                }
            }
            let q = PathQuantities::from_derivatives(&d);
            let p = pose(y, i);
            *heading = p.theta.sin_cos();
            let e = TrackingError::with_heading_trig(&p, q.position, q.theta_d, *heading);
            quadratic_form += w.gx * e.xe * e.xe + w.gy * e.ye * e.ye + w.gtheta * e.thetae * e.thetae;
            ev.quantities = q;
            ev.error = e;
            ev.sigma = s - s0;
        }
        let omega0 = f.sync.omega0.value(t);
        // (20), with ϖᵢ = ṡ₀ (16).
        let s0_dot = frozen_s0_dot.unwrap_or_else(|| f.sync.centre_rate(t, omega0, quadratic_form));
        self.shared = SharedEval { t, omega0, quadratic_form, s0_dot };
        if !s0_dot.is_finite() {
            return Err(self.diagnose(t));
        }
        let mut all_finite = true;
        for (i, (ev, &(sn, cs))) in self.robots.iter_mut().zip(&self.heading).enumerate() {
            let g = match &self.gains {
                Gains::Uniform(g) => g,
                Gains::PerRobot(v) => &v[i],
            };
            let trig_e = ev.error.thetae.sin_cos();
            ev.command = kinematic_command_with_trig(&ev.error, &ev.quantities, g, s0_dot, trig_e); // (12), (18)
            ev.phi = phi_with_trig(&ev.error, &ev.quantities, g.gamma, ev.sigma, trig_e); // (18)
            ev.s_dot = f.sync.path_rate(ev.phi, s0_dot); // (22)
            all_finite &= (ev.command.v + ev.command.omega + ev.s_dot).is_finite();
            // The rates here rather than in a third pass over every robot (what
            // `write_rates` computes, with the same roundings).
            if let Some(dy) = rates.as_deref_mut() {
                write_robot_rates(ev, (sn, cs), &mut dy[ROBOT_STATES * i..ROBOT_STATES * (i + 1)]);
            }
        }
        if let Some(dy) = rates {
            let last = dy.len() - 1;
            dy[last] = s0_dot;
        }
        if all_finite {
            Ok(())
        } else {
            Err(self.diagnose(t))
        }
    }

    /// Names the first non-finite quantity, upstream first (slow path, after a failure).
    fn diagnose(&self, t: f64) -> NumericalFailure {
        let fail = |robot: &str, quantity: &str| NumericalFailure::NonFinite {
            robot: robot.to_string(),
            t,
            quantity: quantity.to_string(),
        };
        for (robot, ev) in self.formation.robots.iter().zip(&self.robots) {
            let q = &ev.quantities;
            let checks: [(&str, f64); 11] = [
                ("desired position ξ", q.position.x + q.position.y),
                ("path tangent ξ'", q.tangent.x + q.tangent.y),
                ("speed per unit parameter v̄_d", q.v_bar),
                ("turn rate per unit parameter ω̄_d", q.omega_bar),
                ("tracking error x_e", ev.error.xe),
                ("tracking error y_e", ev.error.ye),
                ("tracking error θ_e", ev.error.thetae),
                ("path-parameter error sᵢ − s₀", ev.sigma),
                ("forward velocity v", ev.command.v),
                ("angular velocity ω", ev.command.omega),
                ("path-parameter rate ṡᵢ", ev.s_dot),
            ];
            if let Some((name, _)) = checks.iter().find(|(_, v)| !v.is_finite()) {
                return fail(&robot.name, name);
            }
        }
        let shared =
            [("desired formation speed ω₀(t)", self.shared.omega0), ("centre rate ṡ₀", self.shared.s0_dot)];
        let name = shared.iter().find(|(_, v)| !v.is_finite()).map_or("state", |(n, _)| n);
        fail("formation", name)
    }

    /// The per-robot results of the last evaluation.
    pub fn robots(&self) -> &[RobotEval] {
        &self.robots
    }

    /// The shared results of the last evaluation.
    pub fn shared(&self) -> &SharedEval {
        &self.shared
    }

    /// The closed-loop vector field: writes `dy/dt` at `(t, y)` into `dy`.
    /// (1) for the poses, (22) for sᵢ, (20) for s₀. After an error `dy` is unspecified.
    pub fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        self.evaluate_impl(t, y, None, None, Some(dy))
    }

    /// Writes (1), (22), (20) from the last evaluation into `dy`.
    #[inline]
    fn write_rates(&self, dy: &mut [f64]) {
        for ((ev, &heading), d) in
            self.robots.iter().zip(&self.heading).zip(dy.chunks_exact_mut(ROBOT_STATES))
        {
            write_robot_rates(ev, heading, d);
        }
        let last = dy.len() - 1;
        dy[last] = self.shared.s0_dot;
    }

    /// V (14) at the last evaluated state: `½ Σ (x_e² + y_e² + θ_e² + γ (sᵢ − s₀)²)`.
    pub fn lyapunov(&self) -> f64 {
        0.5 * self
            .formation
            .robots
            .iter()
            .zip(&self.robots)
            .map(|(r, ev)| ev.error.norm_squared() + r.gains.gamma * ev.sigma * ev.sigma)
            .sum::<f64>()
    }

    /// The right-hand side of (19) at the last evaluated state:
    /// `−Σ (k1 x_e² + k2 θ_e² + ε_ω φ tanh φ)`.
    pub fn lyapunov_rate_rhs19(&self) -> f64 {
        let eps = self.formation.sync.eps_omega;
        -self
            .formation
            .robots
            .iter()
            .zip(&self.robots)
            .map(|(r, ev)| {
                let e = &ev.error;
                r.gains.k1 * e.xe * e.xe + r.gains.k2 * e.thetae * e.thetae + eps * ev.phi * ev.phi.tanh()
            })
            .sum::<f64>()
    }
}

impl crate::integrator::OdeSystem for ClosedLoop<'_> {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        ClosedLoop::rhs(self, t, y, dy)
    }
}
