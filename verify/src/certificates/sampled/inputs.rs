//! The inputs of certificate S that come from the file (docs/theory.md section 10):
//! per robot the sampled plant — kinematic, or the dynamic loop with the file's model
//! and the `true_within` box — with ω₀, ω₀′ and the path rates it needs.

use formation_core::interval::Interval;

use super::dynamic::DynamicModel;
use super::Plant;
use crate::cert_inputs::Common;
use crate::context::Context;

/// S linearises the unsaturated loop: the nominal inputs v̄ϖ, w̄ϖ must stay strictly
/// inside the robot's actuator limits (then small errors do too); or which one does not.
pub(crate) fn unsaturated(
    robot: &formation_core::formation::Robot,
    pr: &crate::cert_inputs::PathRanges,
    common: &Common,
) -> Result<(), String> {
    let w_hi = Interval::point(common.w_hi);
    let nominal = [
        ("v_max", robot.limits.v_max, (Interval::point(pr.v_max()) * w_hi).hi(), "v̄ϖ"),
        ("omega_max", robot.limits.omega_max, (Interval::point(pr.w_abs_max()) * w_hi).hi(), "|w̄|ϖ"),
    ];
    match nominal.into_iter().find(|(_, l, b, _)| l.is_some_and(|l| l <= *b)) {
        Some((name, Some(l), bound, what)) => Err(format!(
            "the nominal input {what} reaches {bound:.6}, not below {name} = {l}: S linearises the unsaturated loop"
        )),
        _ => Ok(()),
    }
}

/// Robot i's plant for S: `Kinematic`, or the dynamic loop of the file's `model` with
/// the `true_within` box as the second (`omega0` from [`omega0_ranges`], `None` for a
/// kinematic file); or why S cannot describe the robot's loop.
pub(crate) fn plant_of(
    cx: &Context<'_>,
    i: usize,
    omega0: Option<&Result<[(f64, f64); 3], String>>,
) -> Result<(Plant, Option<Plant>), String> {
    match cx.problem.dynamics.as_ref().zip(omega0) {
        None => Ok((Plant::Kinematic, None)),
        Some((dynamics, om)) => {
            let (file, within) = dynamic_model(cx, i, &dynamics[i], om)?;
            Ok((Plant::Dynamic(file), Some(Plant::Dynamic(within))))
        }
    }
}

/// ω₀ and ω₀′ over the run and the ramp `[1 − κ1, 1]` (ϖ̇ of the dynamic S), or why not.
pub(crate) fn omega0_ranges(cx: &Context<'_>, common: &Common) -> Result<[(f64, f64); 3], String> {
    let sync = &cx.problem.formation.sync;
    let om1 = crate::certificates::torque::omega0_prime(cx.problem, cx.t_range.1)?;
    let ramp = ((Interval::ONE - sync.kappa1).lo(), 1.0);
    (om1.is_finite() && common.w_lo.is_finite() && common.w_hi.is_finite())
        .then_some([(common.w_lo, common.w_hi), (om1.lo(), om1.hi()), ramp])
        .ok_or_else(|| "ω₀ or ω₀′ has no finite bound".to_string())
}

/// Robot i's dynamic data for S: the file's model (Θ of the true `model`) and the
/// `true_within` box, with K1, v̄′, ω̄′ and ϖ̇; or why S cannot describe the loop.
fn dynamic_model(
    cx: &Context<'_>,
    i: usize,
    d: &formation_core::dynamic_loop::RobotDynamics,
    omega0: &Result<[(f64, f64); 3], String>,
) -> Result<(DynamicModel, DynamicModel), String> {
    let robot = &cx.problem.formation.robots[i];
    if robot.limits.tau_max.is_some() {
        return Err(
            "`tau_max` is set: S linearises the unsaturated loop and does not bound the nominal torque"
                .into(),
        );
    }
    let [omega0, omega0_prime, ramp] = omega0.clone()?;
    let m = &d.plant;
    if m.m_bar[(0, 1)] != 0.0 || m.m_bar[(1, 0)] != 0.0 {
        return Err("M̄ is not diagonal: Θ does not describe the model".into());
    }
    if m.b_bar != d.b_bar {
        return Err("the controller's B̄ differs from the plant's: (34) does not cancel it".into());
    }
    let path = cx
        .problem
        .interval_paths
        .get(i)
        .and_then(|x| x.as_ref())
        .ok_or("the path has no interval enclosure")?;
    let [v_prime, w_prime] = crate::cert_inputs::path_rates(path.as_ref(), cx.s_range, cx.cancel())?;
    let theta = m.theta();
    let file = DynamicModel {
        theta: std::array::from_fn(|j| (theta[j], theta[j])),
        k1: [[d.k1[(0, 0)], d.k1[(0, 1)]], [d.k1[(1, 0)], d.k1[(1, 1)]]],
        v_prime,
        w_prime,
        omega0,
        omega0_prime,
        ramp,
        kappa2: cx.problem.formation.sync.kappa2,
    };
    let within = DynamicModel {
        theta: std::array::from_fn(|j| {
            let b = &d.bounds[j];
            ((Interval::point(b.centre) - b.radius).lo(), (Interval::point(b.centre) + b.radius).hi())
        }),
        ..file
    };
    if within.theta[1].0 <= 0.0 || within.theta[2].0 <= 0.0 {
        return Err("the `true_within` box allows M̄ᵢᵢ ≤ 0".into());
    }
    Ok((file, within))
}
