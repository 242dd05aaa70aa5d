//! The machinery of the dynamic sampled claims (`eq19.lyapunov` in its dynamic form,
//! `eq36.v2_decrease`, the search of `eq37.intended`). Random states of the dynamic
//! loop extend those of [`crate::cases`] with `ν_e = ν − α` and an estimate Θ̂ inside
//! the projection set; α and α̇ (30) are computed here by forward-mode
//! differentiation (`crate::dual`), independently of `formation-core`, and V̇, V̇₂
//! by the exact chain rule through V (14) and V₂ (33).

use nalgebra::{Matrix2, Matrix6, Vector2, Vector6};
use serde_json::{json, Value};

use formation_core::dynamic_loop::{regressor, DynamicLoop, RobotDynamics, DYNAMIC_ROBOT_STATES};
use formation_core::tracking::wrap_angle;
use formation_core::{Formation, NumericalFailure};

use crate::cases::{shrink_by, Case, Coordinates, Domain};
use crate::context::{Context, Outcome};
use crate::dual::Dual;
use crate::lyapunov::lyapunov_rate_in;
use crate::problem::DynamicVectorField;
use crate::sampled::Judged;
use crate::sampling::{run_batches, salt, Xoshiro256};

/// Half-widths of the box of `ν_e = ν − α` drawn around the virtual control: 1 m/s, 2 rad/s.
pub const NU_E_BOX: [f64; 2] = [1.0, 2.0];

/// Names of the entries of Θ (docs/theory.md section 4), for reports.
pub const PARAMETER_NAMES: [&str; 6] = ["m_c a", "M̄11", "M̄22", "D̄11", "D̄12", "D̄22"];

/// One robot's dynamic part of a case.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DynamicRobotCase {
    /// `ν − α = (v − α_v, ω − α_ω)`.
    pub nu_e: [f64; 2],
    /// The estimate Θ̂.
    pub theta_hat: [f64; 6],
}

/// A state of the dynamic loop: the kinematic case plus ν_e and Θ̂ per robot.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DynamicCase {
    /// t, s₀ and per robot (sᵢ, pose offsets).
    pub base: Case,
    /// Per robot ν_e and Θ̂.
    pub robots: Vec<DynamicRobotCase>,
}

/// Where dynamic cases are drawn: the kinematic [`Domain`], `ν_e` in ±`nu_e`, each
/// Θ̂ⱼ in its projection set `|Θ̂ⱼ − cⱼ| ≤ µ_Mⱼ + kⱼ`.
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicDomain {
    /// The kinematic part.
    pub base: Domain,
    /// Half-widths of the ν_e box.
    pub nu_e: [f64; 2],
    /// Per robot, the projection set of each parameter.
    pub estimates: Vec<[(f64, f64); 6]>,
    /// Per robot, the shrink target of Θ̂: the true Θ (clamped into the set).
    pub targets: Vec<[f64; 6]>,
    /// Draw every sᵢ equal to s₀ and keep them so when shrinking (the family of
    /// states of docs/theory.md erratum 5).
    pub pin_s: bool,
}

impl DynamicDomain {
    /// The domain of `dynamics` around the kinematic `base`.
    pub fn new(base: Domain, dynamics: &[RobotDynamics]) -> Self {
        let estimates: Vec<[(f64, f64); 6]> = dynamics
            .iter()
            .map(|d| {
                std::array::from_fn(|j| {
                    let b = &d.bounds[j];
                    let w = b.radius + b.layer;
                    (b.centre - w, b.centre + w)
                })
            })
            .collect();
        let targets = dynamics
            .iter()
            .zip(&estimates)
            .map(|(d, e)| {
                let theta = d.plant.theta();
                std::array::from_fn(|j| theta[j].clamp(e[j].0, e[j].1))
            })
            .collect();
        DynamicDomain { base, nu_e: NU_E_BOX, estimates, targets, pin_s: false }
    }

    /// Bounds and shrink target of coordinate `k` (see [`Coordinates`] for [`DynamicCase`]).
    pub(crate) fn bounds(&self, k: usize, case: &DynamicCase) -> ((f64, f64), f64) {
        let nb = case.base.coords();
        if self.pin_s && (k == 1 || ((2..nb).contains(&k) && (k - 2).is_multiple_of(4))) {
            let cur = case.base.coord(k);
            return ((cur, cur), cur);
        }
        if k < nb {
            return self.base.bounds(k, &case.base);
        }
        let (i, j) = ((k - nb) / 8, (k - nb) % 8);
        if j < 2 {
            ((-self.nu_e[j], self.nu_e[j]), 0.0)
        } else {
            (self.estimates[i][j - 2], self.targets[i][j - 2])
        }
    }
}

impl DynamicCase {
    /// A case for `n` robots, all zeros.
    pub fn zeros(n: usize) -> Self {
        DynamicCase { base: Case::zeros(n), robots: vec![DynamicRobotCase::default(); n] }
    }

    /// Draws a case into `self` (no allocation): the kinematic part as
    /// [`Case::draw`], then ν_e uniform in its box and each Θ̂ⱼ uniform in its set,
    /// one time in eight on one of its two boundaries (where the projection acts).
    pub fn draw(&mut self, rng: &mut Xoshiro256, d: &DynamicDomain) {
        self.base.draw(rng, &d.base);
        if d.pin_s {
            let s0 = self.base.s0;
            self.base.robots.iter_mut().for_each(|r| r.s = s0);
        }
        for (r, est) in self.robots.iter_mut().zip(&d.estimates) {
            r.nu_e = [rng.uniform(-d.nu_e[0], d.nu_e[0]), rng.uniform(-d.nu_e[1], d.nu_e[1])];
            for (th, &(lo, hi)) in r.theta_hat.iter_mut().zip(est) {
                *th = if rng.one_in(8) {
                    if rng.one_in(2) {
                        lo
                    } else {
                        hi
                    }
                } else {
                    rng.uniform(lo, hi)
                };
            }
        }
    }
}

impl Coordinates for DynamicCase {
    fn coords(&self) -> usize {
        self.base.coords() + 8 * self.robots.len()
    }
    fn coord(&self, k: usize) -> f64 {
        let nb = self.base.coords();
        if k < nb {
            return self.base.coord(k);
        }
        let r = &self.robots[(k - nb) / 8];
        match (k - nb) % 8 {
            j @ 0..=1 => r.nu_e[j],
            j => r.theta_hat[j - 2],
        }
    }
    fn set_coord(&mut self, k: usize, v: f64) {
        let nb = self.base.coords();
        if k < nb {
            return self.base.set_coord(k, v);
        }
        let r = &mut self.robots[(k - nb) / 8];
        match (k - nb) % 8 {
            j @ 0..=1 => r.nu_e[j] = v,
            j => r.theta_hat[j - 2] = v,
        }
    }
}

/// What this module computes for one robot: errors (7), path quantities, φ (18),
/// and α (30) with its derivative along the direction given.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct RobotTerms {
    pub xe: Dual,
    pub ye: Dual,
    pub te: Dual,
    pub v_bar: Dual,
    pub omega_bar: Dual,
    pub phi: f64,
    /// `(α_v, α_ω)` with `α̇` in the `d` parts.
    pub alpha: [Dual; 2],
}

impl RobotTerms {
    pub(crate) fn alpha(&self) -> Vector2<f64> {
        Vector2::new(self.alpha[0].v, self.alpha[1].v)
    }
    pub(crate) fn alpha_dot(&self) -> Vector2<f64> {
        Vector2::new(self.alpha[0].d, self.alpha[1].d)
    }
}

/// The problem's dynamic data, with what the chain rule needs precomputed.
#[derive(Debug)]
pub(crate) struct DynData<'a> {
    pub f: &'a Formation,
    pub dynamics: &'a [RobotDynamics],
    pub field: &'a dyn DynamicVectorField,
    /// `Γ⁻¹` per robot (zero when Γ is singular).
    pub gain_inv: Vec<Matrix6<f64>>,
    /// `½ (Γ⁻¹ + Γ⁻ᵀ)`, so that `d/dt ½ Θ̃ᵀΓ⁻¹Θ̃ = −Θ̃ᵀ Γ_sym⁻¹ dΘ̂/dt` exactly.
    pub gain_inv_sym: Vec<Matrix6<f64>>,
    /// The caller's flag ([`Context::cancel`]).
    pub cancel: Option<formation_core::Cancel>,
}

impl<'a> DynData<'a> {
    /// The dynamic data of `cx`'s problem, if it is dynamic.
    pub(crate) fn of(cx: &Context<'a>) -> Option<DynData<'a>> {
        let p = cx.problem;
        let dynamics = p.dynamics.as_deref()?;
        let gain_inv: Vec<Matrix6<f64>> =
            dynamics.iter().map(|d| d.gain.try_inverse().unwrap_or_else(Matrix6::zeros)).collect();
        let gain_inv_sym = gain_inv.iter().map(|g| (g + g.transpose()) * 0.5).collect();
        Some(DynData {
            f: &p.formation,
            dynamics,
            field: p.dynamic_field.as_ref(),
            gain_inv,
            gain_inv_sym,
            cancel: cx.cancel.clone(),
        })
    }
}

/// Scratch space of one dynamic evaluation (reused across cases).
#[derive(Clone, Debug)]
pub(crate) struct DynScratch {
    pub y: Vec<f64>,
    pub dy: Vec<f64>,
    /// `[ξ, ξ', ξ'', ξ''']` of each robot at its sᵢ.
    pub derivs: Vec<[Vector2<f64>; 4]>,
    pub terms: Vec<RobotTerms>,
}

impl DynScratch {
    pub(crate) fn new(n: usize) -> Self {
        let len = DYNAMIC_ROBOT_STATES * n + 1;
        DynScratch {
            y: vec![0.0; len],
            dy: vec![0.0; len],
            derivs: vec![[Vector2::zeros(); 4]; n],
            terms: vec![RobotTerms::default(); n],
        }
    }

    /// Writes the state of `case` into `self.y`: poses and sᵢ from the offsets,
    /// Θ̂, s₀, and `ν = α + ν_e` with α evaluated here.
    pub(crate) fn fill(&mut self, f: &Formation, case: &DynamicCase) {
        for (i, (((robot, rc), dc), d)) in
            f.robots.iter().zip(&case.base.robots).zip(&case.robots).zip(&mut self.derivs).enumerate()
        {
            robot.path.eval_into(rc.s, d);
            let theta_d = d[1].y.atan2(d[1].x);
            let b = DYNAMIC_ROBOT_STATES * i;
            self.y[b] = d[0].x + rc.dx;
            self.y[b + 1] = d[0].y + rc.dy;
            self.y[b + 2] = theta_d + rc.dtheta;
            self.y[b + 3] = rc.s;
            self.y[b + 4] = 0.0;
            self.y[b + 5] = 0.0;
            self.y[b + 6..b + 12].copy_from_slice(&dc.theta_hat);
        }
        let last = self.y.len() - 1;
        self.y[last] = case.base.s0;
        self.dy.fill(0.0);
        robot_terms(f, case.base.t, &self.y, &self.dy, &self.derivs, &mut self.terms);
        for (i, (t, dc)) in self.terms.iter().zip(&case.robots).enumerate() {
            let b = DYNAMIC_ROBOT_STATES * i;
            self.y[b + 4] = t.alpha[0].v + dc.nu_e[0];
            self.y[b + 5] = t.alpha[1].v + dc.nu_e[1];
        }
    }
}

/// Errors (7), φ (18) and α (30) of every robot at `(t, y)`, with their derivatives
/// along `(1, dir)` in the dual parts (path derivatives `derivs` up to ξ''' at each
/// sᵢ): α̇ exactly, including s̈₀ of (20) through the quadratic form Q. α does not
/// depend on ν or Θ̂, so it is the same before and after ν is set.
pub(crate) fn robot_terms(
    f: &Formation,
    t: f64,
    y: &[f64],
    dir: &[f64],
    derivs: &[[Vector2<f64>; 4]],
    out: &mut [RobotTerms],
) {
    let sync = &f.sync;
    let w = sync.weights;
    let mut q = Dual::constant(0.0);
    for (i, (d, o)) in derivs.iter().zip(out.iter_mut()).enumerate() {
        let b = DYNAMIC_ROBOT_STATES * i;
        let sd = dir[b + 3];
        let c = |k: usize| (Dual::new(d[k].x, d[k + 1].x * sd), Dual::new(d[k].y, d[k + 1].y * sd));
        let ((px, py), (x1, y1), (x2, y2)) = (c(0), c(1), c(2));
        let speed2 = x1 * x1 + y1 * y1;
        o.v_bar = speed2.sqrt(); // (5)
        o.omega_bar = (x1 * y2 - x2 * y1) / speed2; // curvature form, section 1
        let theta_d = y1.atan2(x1); // (3)
        let th = Dual::new(y[b + 2], dir[b + 2]);
        let (sn, cs) = (th.sin(), th.cos());
        let ex = Dual::new(y[b], dir[b]) - px;
        let ey = Dual::new(y[b + 1], dir[b + 1]) - py;
        // (7)
        o.xe = cs * ex + sn * ey;
        o.ye = -(sn * ex) + cs * ey;
        let raw = th - theta_d;
        o.te = Dual::new(wrap_angle(raw.v), raw.d);
        q = q + o.xe * o.xe * w.gx + o.ye * o.ye * w.gy + o.te * o.te * w.gtheta;
    }
    let mut om = [0.0; 2];
    sync.omega0.eval_into(t, &mut om);
    let decay = (-sync.kappa2 * t).exp();
    let ramp = Dual::new(1.0 - sync.kappa1 * decay, sync.kappa1 * sync.kappa2 * decay);
    // (20): ṡ₀ = ω₀(t) (1 − κ1 e^{−κ2 t}) (1 − κ3 tanh Q), with s̈₀ in the dual part.
    let s0_dot = Dual::new(om[0], om[1]) * ramp * (-(q.tanh() * sync.kappa3) + 1.0);
    let s0 = y[y.len() - 1];
    for (i, (robot, o)) in f.robots.iter().zip(out.iter_mut()).enumerate() {
        let g = &robot.gains;
        let (xe, ye, te, vb, wb) = (o.xe, o.ye, o.te, o.v_bar, o.omega_bar);
        // (12), (18) as the virtual control α (30).
        o.alpha[0] = -(xe * g.k1) + vb * s0_dot * te.cos();
        o.alpha[1] = -(te * g.k2) - ye * vb * s0_dot * te.sinc() + wb * s0_dot;
        let sigma = y[DYNAMIC_ROBOT_STATES * i + 3] - s0;
        let (st, ct) = te.v.sin_cos();
        // φ of (18)
        o.phi = -vb.v * ct * xe.v + ye.v * vb.v * st - te.v * wb.v + g.gamma * sigma;
    }
}

/// V, V₂ and their rates at one dynamic state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct DynamicRates {
    /// V̇ by the chain rule through V (14).
    pub v_dot: f64,
    /// `rhs(19) + Σ (x_e ν_ev + θ_e ν_eω)`.
    pub rhs19_coupled: f64,
    /// `1 + Σ|terms|` of the identity.
    pub scale19: f64,
    /// V̇₂ by the chain rule through V₂ (33).
    pub v2_dot: f64,
    /// The bound of (36).
    pub bound36: f64,
    /// `1 + Σ|terms|` of V̇₂ and the bound.
    pub scale36: f64,
    /// V (14).
    pub v: f64,
    /// V₂ (33).
    pub v2: f64,
}

/// V̇ and V̇₂ from `sc.y`, `sc.dy` (the field under test) and `sc.terms` (α̇ along `sc.dy`):
///
/// ```text
/// V̇  = ∇V · f                                                  (14), chain rule as in (19)
/// V̇₂ = V̇ + Σ ν_eᵀ M̄ (ν̇ − α̇) − Σ Θ̃ᵀ Γ⁻¹ dΘ̂/dt                  (33), ν_e = ν − α, Θ̃ = Θ − Θ̂
/// ```
///
/// with the true M̄, Θ, and the symmetric parts of M̄ and Γ⁻¹.
pub(crate) fn dynamic_rates(data: &DynData<'_>, sc: &DynScratch) -> DynamicRates {
    let f = data.f;
    let (y, dy) = (&sc.y, &sc.dy);
    let lr = lyapunov_rate_in(f, y, dy, &sc.derivs, DYNAMIC_ROBOT_STATES);
    let eps = f.sync.eps_omega;
    let s0 = y[y.len() - 1];
    let mut r = DynamicRates { v_dot: lr.v_dot, scale19: lr.scale, ..DynamicRates::default() };
    let (mut coupling, mut extra, mut bound, mut v, mut v2_extra) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut scale36 = lr.scale;
    for (i, (((robot, d), t), (gi, gs))) in f
        .robots
        .iter()
        .zip(data.dynamics)
        .zip(&sc.terms)
        .zip(data.gain_inv.iter().zip(&data.gain_inv_sym))
        .enumerate()
    {
        let b = DYNAMIC_ROBOT_STATES * i;
        let g = &robot.gains;
        let nu = Vector2::new(y[b + 4], y[b + 5]);
        let nu_dot = Vector2::new(dy[b + 4], dy[b + 5]);
        let est = Vector6::from_column_slice(&y[b + 6..b + 12]);
        let est_dot = Vector6::from_column_slice(&dy[b + 6..b + 12]);
        let (alpha, alpha_dot) = (t.alpha(), t.alpha_dot());
        let nu_e = nu - alpha;
        let theta = d.plant.theta();
        let tilde = theta - est;
        let m = d.plant.m_bar;
        let m_sym: Matrix2<f64> = (m + m.transpose()) * 0.5;
        let (xe, ye, te) = (t.xe.v, t.ye.v, t.te.v);
        let c = [xe * nu_e.x, te * nu_e.y];
        coupling += c[0] + c[1];
        r.scale19 += c[0].abs() + c[1].abs();
        let kinetic = nu_e.dot(&(m_sym * (nu_dot - alpha_dot)));
        let adapt = tilde.dot(&(gs * est_dot));
        extra += kinetic - adapt;
        let damp = d.plant.d_bar + d.k1;
        let dissipation = g.k1 * xe * xe + g.k2 * te * te + eps * t.phi * t.phi.tanh();
        let nu_term = nu_e.dot(&(damp * nu_e));
        bound -= dissipation + nu_term;
        let sigma = y[b + 3] - s0;
        v += 0.5 * (xe * xe + ye * ye + te * te + g.gamma * sigma * sigma);
        v2_extra += 0.5 * (nu_e.dot(&(m * nu_e)) + tilde.dot(&(gi * tilde)));
        // Rounding scale: every product that enters V̇₂ or the bound, in absolute value,
        // including the torque law's terms that cancel in M̄ν̇ (34), (29).
        let phi_m = regressor(nu, alpha, alpha_dot).abs();
        let torque = phi_m * (est.abs() + theta.abs())
            + d.k1.abs() * nu_e.abs()
            + Vector2::new(xe.abs(), te.abs())
            + d.plant.c_bar(nu.y).abs() * nu.abs()
            + d.plant.d_bar.abs() * (nu.abs() + alpha.abs())
            + m.abs() * (nu_dot.abs() + alpha_dot.abs());
        scale36 += c[0].abs()
            + c[1].abs()
            + nu_e.abs().dot(&torque)
            + tilde.abs().dot(&(gs.abs() * est_dot.abs()))
            + dissipation.abs()
            + nu_e.abs().dot(&(damp.abs() * nu_e.abs()));
    }
    r.rhs19_coupled = lr.rhs19 + coupling;
    r.v2_dot = r.v_dot + extra;
    r.bound36 = bound;
    r.scale36 = scale36;
    r.v = v;
    r.v2 = v + v2_extra;
    r
}

/// Fills the state, applies the dynamic field under test, and computes α̇ along it.
pub(crate) fn evaluate(
    data: &DynData<'_>,
    lp: &mut DynamicLoop<'_>,
    sc: &mut DynScratch,
    case: &DynamicCase,
) -> Result<DynamicRates, NumericalFailure> {
    let f = data.f;
    sc.fill(f, case);
    data.field.rhs(lp, case.base.t, &sc.y, &mut sc.dy)?;
    if let Some(i) = sc.dy.iter().position(|v| !v.is_finite()) {
        return Err(NumericalFailure::NonFinite {
            robot: f.robots.get(i / DYNAMIC_ROBOT_STATES).map_or("formation".into(), |r| r.name.clone()),
            t: case.base.t,
            quantity: "dynamic state derivative".into(),
        });
    }
    robot_terms(f, case.base.t, &sc.y, &sc.dy, &sc.derivs, &mut sc.terms);
    Ok(dynamic_rates(data, sc))
}

/// A per-case test of a dynamic state (`badness > 1` fails; larger `metric` is worse).
pub(crate) trait DynJudge: Sync {
    fn judge(&self, r: &DynamicRates) -> Judged;
}

/// The merged results of a dynamic sampled run.
pub(crate) type DynRun = crate::sampled::SampleRun<DynamicCase>;

/// Draws `cases` dynamic cases from `domain` in the streams of `salt_id` and judges
/// each; `None` if the caller's flag stopped it (checked before every case).
pub(crate) fn sample(
    data: &DynData<'_>,
    cases: u64,
    seed: u64,
    salt_id: &str,
    domain: &DynamicDomain,
    judge: &dyn DynJudge,
) -> Option<DynRun> {
    let n = data.f.robots.len();
    let batches = run_batches(
        cases,
        seed,
        salt(salt_id),
        data.cancel.as_ref(),
        || (DynamicLoop::new(data.f, data.dynamics), DynScratch::new(n), DynamicCase::zeros(n)),
        |(lp, sc, case), rng, range| {
            let mut out = DynRun::default();
            for k in range {
                if crate::control::is_set(data.cancel.as_ref()) {
                    break;
                }
                case.draw(rng, domain);
                let judged = evaluate(data, lp, sc, case).map(|r| judge.judge(&r)).map_err(|e| e.to_string());
                out.record(k, case, judged);
            }
            out
        },
    )?;
    let mut run = DynRun::default();
    for b in batches {
        run.merge(b);
    }
    Some(run)
}

/// Shrinks a failing dynamic case; a case whose evaluation fails counts as passing.
pub(crate) fn shrink_failure(
    data: &DynData<'_>,
    domain: &DynamicDomain,
    case: &DynamicCase,
    judge: &dyn DynJudge,
) -> DynamicCase {
    let n = data.f.robots.len();
    let mut lp = DynamicLoop::new(data.f, data.dynamics);
    let mut sc = DynScratch::new(n);
    shrink_by(
        case,
        |k, c| domain.bounds(k, c),
        |c| evaluate(data, &mut lp, &mut sc, c).map_or(0.0, |r| judge.judge(&r).badness),
    )
}

/// The dynamic case as JSON: `t`, `s0`, the `state` in the dynamic layout (12 per
/// robot: x, y, θ, s, v, ω, Θ̂₁…Θ̂₆; then s₀), and per robot its pose, offsets,
/// errors (7), ν_e, Θ̂ and Θ̃ = Θ − Θ̂.
pub(crate) fn case_json(data: &DynData<'_>, case: &DynamicCase) -> Value {
    let f = data.f;
    let mut sc = DynScratch::new(f.robots.len());
    sc.fill(f, case);
    let robots: Vec<Value> = f
        .robots
        .iter()
        .enumerate()
        .map(|(i, robot)| {
            let (rc, dc, t) = (&case.base.robots[i], &case.robots[i], &sc.terms[i]);
            let b = DYNAMIC_ROBOT_STATES * i;
            let theta = data.dynamics[i].plant.theta();
            let tilde: Vec<f64> = (0..6).map(|j| theta[j] - dc.theta_hat[j]).collect();
            json!({
                "robot": robot.name,
                "x": sc.y[b], "y": sc.y[b + 1], "theta": sc.y[b + 2], "s": rc.s,
                "v": sc.y[b + 4], "omega": sc.y[b + 5],
                "offset": { "dx": rc.dx, "dy": rc.dy, "dtheta": rc.dtheta },
                "xe": t.xe.v, "ye": t.ye.v, "thetae": t.te.v, "s_minus_s0": rc.s - case.base.s0,
                "nu_e": { "v": dc.nu_e[0], "omega": dc.nu_e[1] },
                "theta_hat": dc.theta_hat,
                "theta_tilde": tilde,
            })
        })
        .collect();
    json!({ "t": case.base.t, "s0": case.base.s0, "state": sc.y, "robots": robots })
}

/// The rates of one case, for the report.
pub(crate) fn rates_json(data: &DynData<'_>, case: &DynamicCase) -> Value {
    let mut lp = DynamicLoop::new(data.f, data.dynamics);
    let mut sc = DynScratch::new(data.f.robots.len());
    match evaluate(data, &mut lp, &mut sc, case) {
        Ok(r) => json!({
            "V": r.v, "V2": r.v2, "V_dot": r.v_dot, "rhs19_coupled": r.rhs19_coupled,
            "V2_dot": r.v2_dot, "bound36": r.bound36, "state_derivative": sc.dy,
        }),
        Err(e) => json!({ "numerical_failure": e.to_string() }),
    }
}

/// The sampling domain of the context's dynamic problem.
pub(crate) fn domain(cx: &Context<'_>, data: &DynData<'_>) -> DynamicDomain {
    DynamicDomain::new(Domain::new(cx.t_range, cx.s_range), data.dynamics)
}

/// Status and common evidence of a dynamic sampled claim.
pub(crate) fn outcome(
    cx: &Context<'_>,
    data: &DynData<'_>,
    d: &DynamicDomain,
    id: &str,
    run: &DynRun,
    judge: &dyn DynJudge,
    mut evidence: Value,
) -> Outcome {
    evidence["position_box"] = json!(d.base.position);
    evidence["nu_e_box"] = json!(d.nu_e);
    crate::sampled::outcome_of_run(
        cx.seed,
        id,
        run,
        evidence,
        |c| case_json(data, c),
        |case| {
            let small = shrink_failure(data, d, case, judge);
            let mut ce = case_json(data, &small);
            ce["judged"] = rates_json(data, &small);
            ce
        },
    )
}

/// V₂ (33) at the state `y` (dynamic layout) and time `t`, computed here; `sc` is scratch.
pub(crate) fn lyapunov2_at(data: &DynData<'_>, t: f64, y: &[f64], sc: &mut DynScratch) -> f64 {
    let f = data.f;
    sc.y.copy_from_slice(y);
    for (i, (robot, d)) in f.robots.iter().zip(&mut sc.derivs).enumerate() {
        robot.path.eval_into(y[DYNAMIC_ROBOT_STATES * i + 3], d);
    }
    sc.dy.fill(0.0);
    robot_terms(f, t, &sc.y, &sc.dy, &sc.derivs, &mut sc.terms);
    dynamic_rates(data, sc).v2
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::etsro_problem;
    use crate::gain::{omega0_bounds, Margin};
    use crate::tolerances::Tolerances;

    /// The independent α, α̇, V₂ and V̇₂ agree with `formation-core`'s dynamic loop
    /// (α̇, V₂, and V̇₂ = bound(36) + Σ Θ̃ᵀ(π − proj π)) on random states.
    #[test]
    fn matches_the_core_dynamic_loop() {
        let p = etsro_problem();
        let omega0 = omega0_bounds(&p);
        let margin = Margin::new(&p.formation, &omega0);
        let cx = Context {
            problem: &p,
            seed: 3,
            samples: 0,
            s_range: (2.0, 120.0),
            t_range: (0.0, 20.0),
            tol: Tolerances::default(),
            omega0,
            margin,
            cert: Default::default(),
            cancel: None,
            margins: false,
        };
        let data = DynData::of(&cx).unwrap();
        let d = domain(&cx, &data);
        let n = p.formation.robots.len();
        let mut lp = DynamicLoop::new(&p.formation, data.dynamics);
        let mut sc = DynScratch::new(n);
        let mut case = DynamicCase::zeros(n);
        let mut rng = Xoshiro256::stream(1, 2, 3);
        for _ in 0..200 {
            case.draw(&mut rng, &d);
            let r = evaluate(&data, &mut lp, &mut sc, &case).unwrap();
            lp.evaluate(case.base.t, &sc.y).unwrap();
            let mut correction = 0.0;
            for ((ev, t), dd) in lp.robots().iter().zip(&sc.terms).zip(data.dynamics) {
                let tol = 1e-9 * (1.0 + ev.alpha_dot.norm());
                assert!((ev.alpha_dot - t.alpha_dot()).norm() < tol, "{} vs {}", ev.alpha_dot, t.alpha_dot());
                assert!((ev.nu_e - (ev.nu - t.alpha())).norm() < 1e-12 * (1.0 + ev.nu.norm()));
                let pi = ev.regressor.transpose() * ev.nu_e;
                correction += (dd.plant.theta() - ev.estimate).dot(&(pi - dd.project(&pi, &ev.estimate)));
            }
            assert!((r.v2 - lp.lyapunov2()).abs() < 1e-10 * (1.0 + r.v2), "{} vs {}", r.v2, lp.lyapunov2());
            let core = lp.lyapunov2_rate_bound() + correction;
            assert!(
                (r.v2_dot - core).abs() < 1e-10 * r.scale36,
                "{} vs {core} (scale {})",
                r.v2_dot,
                r.scale36
            );
            let k = lp.lyapunov_rate_kinematic();
            assert!((r.rhs19_coupled - k).abs() < 1e-10 * r.scale19, "{} vs {k}", r.rhs19_coupled);
        }
    }
}
