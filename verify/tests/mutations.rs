//! Mutation check of the verifier: known defects planted through the injection seam
//! (`Problem::with_field`, `with_dynamic_field`, `with_projection` — a vector field or
//! operator passed in by the test, never a cargo feature), each with the claims that
//! must refute it. The unmutated loop passes the same claims; the mutation score
//! (mutants killed by every claim that should catch them) is printed and must be 100 %.

use std::sync::Arc;

use formation_core::closed_loop::{ClosedLoop, ROBOT_STATES};
use formation_core::controller::sinc;
use formation_core::dynamic_loop::{DynamicLoop, DYNAMIC_ROBOT_STATES};
use formation_core::projection::ProjectionBounds;
use formation_core::NumericalFailure;
use formation_verify::fixtures::{etsro_problem, fig4_problem};
use formation_verify::{
    verify_problem, DynamicVectorField, Problem, ProjectionOperator, Report, Status, VectorField,
    VerifyOptions,
};
use nalgebra::Vector2;

/// A planted defect of the kinematic loop (fig. 4, ε_ω = 0.12, (21) limit 1.25).
#[derive(Clone, Copy, Debug)]
enum Kinematic {
    /// No defect: the paper's loop (docs/theory.md) written out here (must agree with the implemented one).
    Exact,
    /// (12) with `+k1 x_e`.
    SignK1,
    /// (18) with `+y_e v̄ ϖ sinc θ_e`.
    SignYe,
    /// (18) without the feed-forward `ω̄_d ϖ`.
    DropFeedForward,
    /// (18) without `−k2 θ_e`.
    DropK2,
    /// (18)/(22) with ε_ω = 1.3, wider than the file's 0.12 and than the (21) limit.
    WideEpsOmega,
    /// (22) without ϖ: `ṡᵢ = −ε_ω tanh φ`.
    DropVarpi,
}

impl VectorField for Kinematic {
    fn rhs(
        &self,
        lp: &mut ClosedLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.evaluate(t, y)?;
        let varpi = lp.shared().s0_dot;
        let f = lp.formation();
        let eps = f.sync.eps_omega;
        for (i, (ev, robot)) in lp.robots().iter().zip(&f.robots).enumerate() {
            let b = ROBOT_STATES * i;
            let (e, q, g) = (&ev.error, &ev.quantities, robot.gains);
            let cs_e = e.thetae.cos();
            // (12), (18), (22) as the spec writes them, then the defect.
            let mut v = -g.k1 * e.xe + q.v_bar * varpi * cs_e;
            let mut w = -g.k2 * e.thetae - e.ye * q.v_bar * varpi * sinc(e.thetae) + q.omega_bar * varpi;
            let mut s_dot = -eps * ev.phi.tanh() + varpi;
            match self {
                Kinematic::Exact => {}
                Kinematic::SignK1 => v += 2.0 * g.k1 * e.xe,
                Kinematic::SignYe => w += 2.0 * e.ye * q.v_bar * varpi * sinc(e.thetae),
                Kinematic::DropFeedForward => w -= q.omega_bar * varpi,
                Kinematic::DropK2 => w += g.k2 * e.thetae,
                Kinematic::WideEpsOmega => s_dot = -1.3 * ev.phi.tanh() + varpi,
                Kinematic::DropVarpi => s_dot -= varpi,
            }
            let (sn, cs) = y[b + 2].sin_cos();
            dy[b] = v * cs;
            dy[b + 1] = v * sn;
            dy[b + 2] = w;
            dy[b + 3] = s_dot;
        }
        let last = dy.len() - 1;
        dy[last] = varpi;
        Ok(())
    }
}

/// A planted defect of the dynamic loop (EtsRo).
#[derive(Clone, Copy, Debug)]
enum Dynamic {
    /// (34) with `+(x_e, θ_e)`.
    TorqueSign,
    /// (34) without the coupling term `−(x_e, θ_e)`.
    DropTorqueCoupling,
    /// (1) driven by α instead of ν: drops the coupling `x_e ν_ev + θ_e ν_eω` of V̇.
    PoseFromAlpha,
    /// (35) without adaptation: Θ̂ frozen.
    NoAdaptation,
}

impl DynamicVectorField for Dynamic {
    fn rhs(
        &self,
        lp: &mut DynamicLoop<'_>,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> Result<(), NumericalFailure> {
        lp.rhs(t, y, dy)?;
        for (i, (ev, d)) in lp.robots().iter().zip(lp.dynamics()).enumerate() {
            let b = DYNAMIC_ROBOT_STATES * i;
            let e = &ev.kinematic.error;
            let coupling = Vector2::new(e.xe, e.thetae);
            let torque = |c: Vector2<f64>| {
                let rhs = -d.k1 * ev.nu_e - ev.regressor * ev.estimate + c;
                d.b_bar.lu().solve(&rhs).map(|tau| d.plant.acceleration(ev.nu, tau))
            };
            match self {
                Dynamic::TorqueSign | Dynamic::DropTorqueCoupling => {
                    let c = if matches!(self, Dynamic::TorqueSign) { coupling } else { Vector2::zeros() };
                    let nu_dot = torque(c).ok_or(NumericalFailure::NonFinite {
                        robot: "planted".into(),
                        t,
                        quantity: "τ".into(),
                    })?;
                    dy[b + 4] = nu_dot.x;
                    dy[b + 5] = nu_dot.y;
                }
                Dynamic::PoseFromAlpha => {
                    let a = &ev.kinematic.command;
                    let (sn, cs) = y[b + 2].sin_cos();
                    dy[b] = a.v * cs;
                    dy[b + 1] = a.v * sn;
                    dy[b + 2] = a.omega;
                }
                Dynamic::NoAdaptation => dy[b + 6..b + 12].iter_mut().for_each(|x| *x = 0.0),
            }
        }
        Ok(())
    }
}

/// A planted defect of the projection operator of section 5.
#[derive(Clone, Copy, Debug)]
enum Projection {
    /// Forgets the factor `1 − Ξ`: proj = π in the layer.
    ForgetsFactor,
    /// The wrong case: scales inward π, passes outward π (the sign test reversed).
    WrongCase,
    /// Cuts outward π to zero in the layer (discontinuous).
    HardCutoff,
    /// Amplifies inward π by `1 + Ξ`.
    AmplifiesInward,
    /// Scales inward π by `1 − Ξ` as well.
    ScalesInward,
}

impl ProjectionOperator for Projection {
    fn project(&self, b: &ProjectionBounds, pi: f64, est: f64) -> f64 {
        let (xi, outward) = (b.xi(est), b.xi_prime(est) * pi > 0.0);
        if xi <= 0.0 {
            return pi;
        }
        match (self, outward) {
            (Projection::ForgetsFactor, _) => pi,
            (Projection::WrongCase, true) => pi,
            (Projection::WrongCase, false) => (1.0 - xi) * pi,
            (Projection::HardCutoff, true) => 0.0,
            (Projection::AmplifiesInward, false) => (1.0 + xi) * pi,
            (Projection::ScalesInward, _) | (_, true) => (1.0 - xi) * pi,
            (_, false) => pi,
        }
    }
}

fn run(p: &Problem, ids: &[&str], samples: u64) -> Report {
    let o = VerifyOptions {
        file: "mutant".into(),
        samples: Some(samples),
        seed: Some(7),
        only: Some(ids.iter().map(|s| s.to_string()).collect()),
        margins: false,
    };
    verify_problem(p, &o).unwrap()
}

fn status(r: &Report, id: &str) -> Status {
    r.claims.iter().find(|c| c.id == id).map(|c| c.status).unwrap()
}

/// One mutant: a name, the problem with the defect planted, and the claims that must
/// refute it.
struct Mutant {
    name: &'static str,
    problem: Problem,
    killers: &'static [&'static str],
}

fn mutants() -> Vec<Mutant> {
    let k = |name, m: Kinematic, killers| Mutant {
        name,
        problem: fig4_problem().with_field(Arc::new(m)),
        killers,
    };
    let d = |name, m: Dynamic, killers| Mutant {
        name,
        problem: etsro_problem().with_dynamic_field(Arc::new(m)),
        killers,
    };
    let pr = |name, m: Projection, killers| Mutant {
        name,
        problem: etsro_problem().with_projection(Arc::new(m)),
        killers,
    };
    vec![
        k("(12) sign of k1 x_e flipped", Kinematic::SignK1, &["eq19.lyapunov"]),
        k("(18) sign of the y_e term flipped", Kinematic::SignYe, &["eq19.lyapunov"]),
        k("(18) feed-forward ω̄_d ϖ dropped", Kinematic::DropFeedForward, &["eq19.lyapunov"]),
        k("(18) −k2 θ_e dropped", Kinematic::DropK2, &["eq19.lyapunov"]),
        k(
            "(18)/(22) ε_ω wider than declared (1.3 vs 0.12)",
            Kinematic::WideEpsOmega,
            &["eq19.lyapunov", "eq22.s_rate"],
        ),
        k("(22) ϖ dropped from ṡᵢ", Kinematic::DropVarpi, &["eq19.lyapunov", "eq22.s_rate"]),
        d("(34) sign of the coupling (x_e, θ_e) flipped", Dynamic::TorqueSign, &["eq36.v2_decrease"]),
        d("(34) coupling term −(x_e, θ_e) dropped", Dynamic::DropTorqueCoupling, &["eq36.v2_decrease"]),
        d(
            "(1) driven by α: coupling x_e ν_ev + θ_e ν_eω dropped",
            Dynamic::PoseFromAlpha,
            &["eq19.lyapunov"],
        ),
        d("(35) adaptation dropped", Dynamic::NoAdaptation, &["eq36.v2_decrease"]),
        pr("projection forgets 1 − Ξ", Projection::ForgetsFactor, &["projection.a"]),
        pr("projection: the wrong case scaled", Projection::WrongCase, &["projection.a", "projection.d"]),
        pr("projection: hard cutoff", Projection::HardCutoff, &["projection.b"]),
        pr("projection amplifies inward π", Projection::AmplifiesInward, &["projection.c"]),
        pr("projection scales inward π", Projection::ScalesInward, &["projection.d"]),
    ]
}

const SAMPLES: u64 = 1500;

/// Every mutant is refuted by every claim listed for it; the unmutated problems
/// (implemented loop, and the paper's loop written out here) pass those claims.
#[test]
fn every_planted_defect_is_refuted_by_the_claims_that_should_catch_it() {
    let mut table = Vec::new();
    let (mut killed, mut total) = (0, 0);
    for m in mutants() {
        let r = run(&m.problem, m.killers, SAMPLES);
        let row: Vec<(&str, Status)> = m.killers.iter().map(|id| (*id, status(&r, id))).collect();
        let dead = row.iter().all(|(_, s)| *s == Status::Refuted);
        total += 1;
        killed += usize::from(dead);
        table.push(format!(
            "{:<55} {}  {}",
            m.name,
            if dead { "killed  " } else { "SURVIVED" },
            row.iter().map(|(id, s)| format!("{id}: {}", s.as_str())).collect::<Vec<_>>().join(", ")
        ));
    }
    println!("mutant × claims that must refute it:\n{}", table.join("\n"));
    println!("mutation score: {killed}/{total} = {:.0} %", 100.0 * killed as f64 / total as f64);
    assert_eq!(killed, total, "surviving mutants:\n{}", table.join("\n"));
}

#[test]
fn the_unmutated_loops_pass_the_killing_claims() {
    let kin = ["eq19.lyapunov", "eq22.s_rate"];
    for p in [fig4_problem(), fig4_problem().with_field(Arc::new(Kinematic::Exact))] {
        let r = run(&p, &kin, SAMPLES);
        for id in kin {
            assert_eq!(status(&r, id), Status::Held, "{id}: {}", r.render_human());
        }
    }
    let dy =
        ["eq19.lyapunov", "eq36.v2_decrease", "projection.a", "projection.b", "projection.c", "projection.d"];
    let r = run(&etsro_problem(), &dy, SAMPLES);
    for id in dy {
        assert!(matches!(status(&r, id), Status::Held | Status::Proved), "{id}: {}", r.render_human());
    }
}
