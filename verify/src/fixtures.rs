//! Formations built by hand in Rust with closed-form paths and interval enclosures,
//! independent of the language: the paper's Fig. 4 and Fig. 5 scenarios (docs/theory.md
//! section 6), a cusp `(s³, s²)`, and an EtsRo dynamic formation (docs/theory.md sections 4–6).
//! For tests, benchmarks and examples.

use std::sync::Arc;

use nalgebra::{Matrix2, Matrix6, Vector2, Vector6};

use formation_core::dynamic_loop::RobotDynamics;
use formation_core::dynamics::WheelParameters;
use formation_core::projection::ProjectionBounds;

use formation_core::interval::Interval;
use formation_core::path::ConstantFunction;
use formation_core::{
    ActuatorLimits, Formation, KinematicGains, Path, Pose, Robot, SimulationSettings, SyncLaw, Weights,
};

use crate::problem::{IntervalFunction, IntervalPath, Problem, Smoothness};

/// One coordinate `f(s) = a s + b + c cos(w s) + d sin(w s)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trig {
    /// Linear rate a.
    pub a: f64,
    /// Constant b.
    pub b: f64,
    /// Cosine amplitude c.
    pub c: f64,
    /// Sine amplitude d.
    pub d: f64,
    /// Angular rate w.
    pub w: f64,
}

impl Trig {
    /// `f⁽ᵏ⁾(s)`: the k-th derivatives of cos and sin cycle with period 4.
    fn eval(&self, s: f64, k: usize) -> f64 {
        let (sn, cs) = (self.w * s).sin_cos();
        let wk = self.w.powi(k as i32);
        let trig = self.c * [cs, -sn, -cs, sn][k % 4] + self.d * [sn, cs, -sn, -cs][k % 4];
        match k {
            0 => self.a * s + self.b + trig,
            1 => self.a + wk * trig,
            _ => wk * trig,
        }
    }

    /// An enclosure of `f⁽ᵏ⁾` over `s`.
    fn eval_interval(&self, s: Interval, k: usize) -> Interval {
        let arg = s * self.w;
        let (sn, cs) = (arg.sin(), arg.cos());
        let wk = Interval::point(self.w).powi(k as i32);
        let trig = [cs, -sn, -cs, sn][k % 4] * self.c + [sn, cs, -sn, -cs][k % 4] * self.d;
        match k {
            0 => s * self.a + self.b + trig,
            1 => wk * trig + self.a,
            _ => wk * trig,
        }
    }
}

/// A path `ξ(s) = (x(s), y(s))` with [`Trig`] coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrigPath {
    /// x(s).
    pub x: Trig,
    /// y(s).
    pub y: Trig,
}

impl Path for TrigPath {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = Vector2::new(self.x.eval(s, k), self.y.eval(s, k));
        }
    }
}

impl IntervalPath for TrigPath {
    /// Smooth everywhere: sums of a linear function and sinusoids (NaI only for a NaI `s`).
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        for (k, o) in out.iter_mut().enumerate() {
            *o = [self.x.eval_interval(s, k), self.y.eval_interval(s, k)];
        }
        formation_core::smoothness::entire(&[s])
    }
}

/// The cusp `ξ(s) = (s³, s²)`: ξ'(0) = 0, so Assumption 1 fails at s = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CuspPath;

impl Path for CuspPath {
    fn max_order(&self) -> usize {
        usize::MAX
    }
    fn eval_into(&self, s: f64, out: &mut [Vector2<f64>]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = match k {
                0 => Vector2::new(s * s * s, s * s),
                1 => Vector2::new(3.0 * s * s, 2.0 * s),
                2 => Vector2::new(6.0 * s, 2.0),
                3 => Vector2::new(6.0, 0.0),
                _ => Vector2::zeros(),
            };
        }
    }
}

impl IntervalPath for CuspPath {
    /// A polynomial: smooth everywhere (the cusp is a stationary point, ξ'(0) = 0,
    /// not a singularity of the parametrisation).
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        for (k, o) in out.iter_mut().enumerate() {
            *o = match k {
                0 => [s.powi(3), s.sqr()],
                1 => [s.sqr() * 3.0, s * 2.0],
                2 => [s * 6.0, Interval::point(2.0)],
                3 => [Interval::point(6.0), Interval::ZERO],
                _ => [Interval::ZERO, Interval::ZERO],
            };
        }
        formation_core::smoothness::entire(&[s])
    }
}

/// A constant ω₀(t) with its enclosure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantOmega0(pub f64);

impl IntervalFunction for ConstantOmega0 {
    fn eval_interval(&self, _t: Interval) -> Interval {
        Interval::point(self.0)
    }
}

/// The paper's synchronisation law (section 6.1) with the given ε_ω and ω₀ = 5.
pub fn paper_sync(eps_omega: f64) -> SyncLaw {
    SyncLaw {
        eps_omega,
        omega0: Arc::new(ConstantFunction(5.0)),
        kappa1: 0.5,
        kappa2: 2.0,
        kappa3: 0.5,
        weights: Weights::IDENTITY,
        s0_start: 2.0,
    }
}

/// A formation of the paper's three robots (section 6.1) on the given paths.
pub fn paper_formation(name: &str, paths: [TrigPath; 3], k1: f64, k2: f64, eps_omega: f64) -> Formation {
    let starts = [(-4.0, 2.0), (-3.5, -1.0), (-3.5, 0.5)];
    let robots = paths
        .iter()
        .zip(starts)
        .enumerate()
        .map(|(i, (p, (x, y)))| Robot {
            name: format!("r{}", i + 1),
            path: Arc::new(*p),
            start: Pose { x, y, theta: std::f64::consts::FRAC_PI_4 },
            s_start: 2.0,
            gains: KinematicGains { k1, k2, gamma: 1.0 },
            limits: ActuatorLimits::default(),
        })
        .collect();
    Formation { name: name.into(), robots, sync: paper_sync(eps_omega), safety_radius: None }
}

/// The Fig. 4 paths: the centre `(0.1 s − 3.5, 0.5 cos(0.1 s))` with world-frame
/// offsets (0, 0), (0, −1), (0, +1).
pub fn fig4_paths() -> [TrigPath; 3] {
    [0.0, -1.0, 1.0].map(|ly| TrigPath {
        x: Trig { a: 0.1, b: -3.5, c: 0.0, d: 0.0, w: 0.1 },
        y: Trig { a: 0.0, b: ly, c: 0.5, d: 0.0, w: 0.1 },
    })
}

/// The Fig. 5 paths (our reading, docs/theory.md section 6): `(0.1 s − 3.5, 0)` and
/// `(0.1 s − 3.5, ∓(1 + 0.5 sin(0.1 s)))`.
pub fn fig5_paths() -> [TrigPath; 3] {
    [0.0, -1.0, 1.0].map(|sign| TrigPath {
        x: Trig { a: 0.1, b: -3.5, c: 0.0, d: 0.0, w: 0.1 },
        y: Trig { a: 0.0, b: sign, c: 0.0, d: 0.5 * sign, w: 0.1 },
    })
}

/// The Fig. 4 formation with the given gains.
pub fn fig4(k1: f64, k2: f64, eps_omega: f64) -> Formation {
    paper_formation("fig4", fig4_paths(), k1, k2, eps_omega)
}

/// A verify problem of the given paths and gains, with interval enclosures.
pub fn paper_problem(name: &str, paths: [TrigPath; 3], k1: f64, k2: f64, eps_omega: f64) -> Problem {
    let f = paper_formation(name, paths, k1, k2, eps_omega);
    let ip: Vec<Arc<dyn IntervalPath>> =
        paths.iter().map(|p| Arc::new(*p) as Arc<dyn IntervalPath>).collect();
    Problem::new(f, SimulationSettings::default()).with_intervals(ip, Arc::new(ConstantOmega0(5.0)))
}

/// The Fig. 4 problem with the printed gains (150, 70, 0.12).
pub fn fig4_problem() -> Problem {
    paper_problem("fig4", fig4_paths(), 150.0, 70.0, 0.12)
}

/// The Fig. 5 problem with the printed gains.
pub fn fig5_problem() -> Problem {
    paper_problem("fig5", fig5_paths(), 150.0, 70.0, 0.12)
}

/// One robot on the cusp `(s³, s²)`, starting at s = −2 so that s = 0 is in range.
pub fn cusp_problem() -> Problem {
    let robot = Robot {
        name: "cusp".into(),
        path: Arc::new(CuspPath),
        start: Pose { x: -8.0, y: 4.0, theta: 0.0 },
        s_start: -2.0,
        gains: KinematicGains { k1: 2.0, k2: 1.0, gamma: 1.0 },
        limits: ActuatorLimits::default(),
    };
    let mut sync = paper_sync(0.5);
    sync.s0_start = -2.0;
    let f = Formation { name: "cusp".into(), robots: vec![robot], sync, safety_radius: None };
    let settings = SimulationSettings { t_end: 1.0, ..SimulationSettings::default() };
    Problem::new(f, settings).with_intervals(vec![Arc::new(CuspPath)], Arc::new(ConstantOmega0(5.0)))
}

/// EtsRo dynamics for each robot of `f` (as `core/tests/common`): the true plant of
/// Table 1 (damping 0.05 N m s), the paper's experimental K1 = diag(25, 35),
/// Γ = `gain` · I, true parameters known within ±50 % (±0.5 absolute for the zero
/// D̄12), layer 10 % of the radius, initial estimates at `scale` × true, ν(0) = 0.
pub fn etsro_dynamics(f: &Formation, scale: f64, gain: f64) -> Vec<RobotDynamics> {
    let plant = WheelParameters::ETSRO.body_model();
    let theta = plant.theta();
    let bounds = std::array::from_fn(|j| {
        let radius = if theta[j] == 0.0 { 0.5 } else { 0.5 * theta[j].abs() };
        ProjectionBounds { centre: theta[j], radius, layer: 0.1 * radius }
    });
    f.robots
        .iter()
        .map(|_| RobotDynamics {
            wheel: WheelParameters::ETSRO,
            plant,
            b_bar: plant.b_bar,
            k1: Matrix2::new(25.0, 0.0, 0.0, 35.0),
            gain: Matrix6::from_diagonal(&Vector6::repeat(gain)),
            bounds,
            initial_estimate: theta * scale,
            nu0: Vector2::zeros(),
        })
        .collect()
}

/// Three EtsRo robots on the Fig. 4 paths (three parallel sinusoids, the paper's
/// experiment 1) with the experimental kinematic gains k1 = 0.04, k2 = 2, ε_ω = 0.5,
/// distinct start poses (erratum 6), estimates 20 % low and Γ = 50 I.
pub fn etsro_problem() -> Problem {
    let name = "etsro";
    let paths = fig4_paths();
    let f = paper_formation(name, paths, 0.04, 2.0, 0.5);
    let dynamics = etsro_dynamics(&f, 0.8, 50.0);
    let ip: Vec<Arc<dyn IntervalPath>> =
        paths.iter().map(|p| Arc::new(*p) as Arc<dyn IntervalPath>).collect();
    let settings = SimulationSettings { t_end: 20.0, ..SimulationSettings::default() };
    Problem::new(f, settings).with_intervals(ip, Arc::new(ConstantOmega0(5.0))).with_dynamics(dynamics)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trig_derivatives_and_enclosures_agree() {
        let p = fig5_paths()[1];
        let h = 1e-5;
        for &s in &[0.0, 1.3, 17.0, 150.0] {
            let d = p.derivatives(s, 3);
            let (dp, dm) = (p.derivatives(s + h, 2), p.derivatives(s - h, 2));
            for k in 0..2 {
                let fd = (dp[k] - dm[k]) / (2.0 * h);
                assert!((fd - d[k + 1]).norm() < 1e-8, "order {k} at {s}");
            }
            let mut out = [[Interval::ZERO; 2]; 4];
            assert!(p.eval_interval(Interval::new(s - 0.01, s + 0.01), &mut out).is_smooth());
            for k in 0..4 {
                assert!(out[k][0].contains(d[k].x) && out[k][1].contains(d[k].y), "order {k} at {s}");
            }
        }
    }
}
