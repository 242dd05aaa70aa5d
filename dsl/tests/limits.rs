//! The limits of the settings (docs/language.md, "Limits of the settings"): one test
//! per rule, each pinning the message — the value, the limit and why — and, for a
//! few, the whole rendered diagnostic (snapshots in tests/snapshots/limits_*.txt).

mod common;
use common::{dynamic_file, err, minimal, ok, snapshot};

/// The adaptation block of the examples with `layer`, `true_within` and `gain` replaced.
fn adapt(gain: &str, layer: &str, within: &str) -> String {
    format!("K1 = diag(25, 35); model = etsro; adapt {{ gain = {gain}; layer = {layer}; true_within = {within}; initial = nominal }}")
}

/// `sync { ... }` of `minimal` replaced by `sync`.
fn with_sync(sync: &str, extra: &str) -> String {
    minimal(extra).replace("sync { eps_omega = 0.1; omega0(t) = 1 }", sync)
}

/// The messages of every error of `source` (unwrapped, one a line).
fn messages(source: &str) -> String {
    match formation_dsl::compile("test.formation", source) {
        Ok(_) => panic!("expected an error for:\n{source}"),
        Err(d) => d.errors().iter().map(|e| e.to_string() + "\n").collect(),
    }
}

fn assert_contains(source: &str, expected: &str) {
    let e = messages(source);
    assert!(e.contains(expected), "expected\n  {expected}\nin\n{e}");
}

#[test]
fn rule_magnitude_every_number_at_most_1e100() {
    let e = messages(&minimal("").replace("start = (0, 0, 0)", "start = (1e101, 0, 0)"));
    assert!(
        e.contains("1e101 is above 1e100 in magnitude, the largest a setting may have: the toolkit multiplies up to three settings (V (14), Ξ, M̄⁻¹), which would overflow double precision"),
        "{e}"
    );
    // The same rule for a start box, a model parameter and nu0.
    assert_contains(
        &minimal("")
            .replace("start = (0, 0, 0)", "start = (0, 0, 0); start_box = ((-1e200, 1), (0, 1), (0, 1))"),
        "-1e200 is above 1e100 in magnitude",
    );
    assert_contains(
        &dynamic_file(&adapt("diag(1, 1, 1, 1, 1, 1)", "0.1", "relative(0.5)"), "nu0 = (2e100, 0)"),
        "2e100 is above 1e100",
    );
    // At the limit: accepted.
    ok(&minimal("").replace("start = (0, 0, 0)", "start = (1e100, 0, 0)"));
}

#[test]
fn rule_scale_every_positive_setting_at_least_1e_100() {
    snapshot("limits_scale", &err(&minimal("").replace("k1 = 1", "k1 = 1e-300")));
    assert_contains(
        &minimal("limits { v_max = 1e-101 }"),
        "v_max = 1e-101 is below 1e-100, the smallest scale a setting may have: products of three such scales would leave the normal range of double precision",
    );
    // Non-negative settings: 0 is allowed, a tiny nonzero value is not.
    ok(&minimal("simulate { sample_period = 0.1; delay = 0 }"));
    assert_contains(
        &minimal("simulate { sample_period = 0.1; delay = 1e-200 }"),
        "delay = 1e-200 is below 1e-100",
    );
    ok(&minimal("").replace("k1 = 1", "k1 = 1e-100"));
}

#[test]
fn rule_omega0_scale_within_the_window() {
    assert_contains(
        &with_sync("sync { eps_omega = 1e-90; omega0(t) = 1e-200 }", ""),
        "omega0 reaches 1e-200 on [0, t_end], outside [1e-100, 1e100]",
    );
}

#[test]
fn rule_integers_exact_below_2_to_53() {
    assert_contains(
        &minimal("verify { seed = 1e19 }"),
        "seed = 10000000000000000000 is above 2^53 = 9007199254740992: integers above it are not exact in double precision, so the value used would not be the one written",
    );
    ok(&minimal("simulate { seed = 9007199254740992 }"));
    assert_contains(
        &minimal("simulate { seed = 9007199254740994 }"),
        "seed = 9007199254740994 is above 2^53",
    );
}

#[test]
fn rule_kappa_one_minus_kappa_resolved() {
    snapshot(
        "limits_kappa",
        &err(&with_sync("sync { eps_omega = 0.1; omega0(t) = 1; kappa1 = 0.999999999999 }", "")),
    );
    assert_contains(
        &with_sync("sync { eps_omega = 0.1; omega0(t) = 1; kappa3 = 0.9999999999 }", ""),
        "kappa3 = 0.9999999999 leaves 1 − kappa3 = 1e-10 below 1e-8",
    );
    ok(&with_sync("sync { eps_omega = 1e-8; omega0(t) = 1; kappa1 = 0.99999999 }", ""));
}

#[test]
fn rule_weights_ratio() {
    assert_contains(
        &with_sync("sync { eps_omega = 0.1; omega0(t) = 1; weights = diag(1, 1e-9, 0) }", ""),
        "the weight gy = 1e-9 is below 1e-8 · the largest weight 1 = 1e-8: its term in the synchronisation law (20) is below the rounding of the others; write 0 to drop it",
    );
    ok(&with_sync("sync { eps_omega = 0.1; omega0(t) = 1; weights = diag(1, 1e-8, 0) }", ""));
}

#[test]
fn rule_eps_omega_resolved_against_omega0() {
    assert_contains(
        &with_sync("sync { eps_omega = 1e-9; omega0(t) = 1 + t }", ""),
        "eps_omega = 1e-9 is below 1e-8 · sup omega0 = 3.1e-7: the synchronisation term of ṡᵢ (22) would be below the rounding of omega0",
    );
}

#[test]
fn rule_path_parameter_resolved_at_the_output_step() {
    snapshot("limits_s", &err(&minimal("").replace("start = (0, 0, 0)", "start = (0, 0, 0); s = 1e16")));
    assert_contains(
        &with_sync("sync { eps_omega = 0.1; omega0(t) = 1; s_start = -2e6 }", ""),
        "robot `r`'s path parameter reaches |s| = 2000000 + 33 = 2.00003e6, above 1e8 · inf omega0 · output_step = 1e6",
    );
    ok(&with_sync("sync { eps_omega = 0.1; omega0(t) = 1; s_start = 9e5 }", ""));
}

#[test]
fn rule_s_range_wide_enough_for_its_magnitude() {
    assert_contains(
        &with_sync(
            "sync { eps_omega = 0.1; omega0(t) = 1; s_start = 1000 }",
            "verify { s_range = (1000, 1000.000000001) }",
        ),
        "`s_range` = (1000, 1000.000000001) is 1.000e-9 wide, below 1e-8 · max(|lo|, |hi|) = 1.000e-5",
    );
}

#[test]
fn rule_tune_boxes_wide_enough_for_their_magnitude() {
    assert_contains(
        &minimal("tune { k1 = (1e6, 1000000.001) }"),
        "`k1` = (1000000, 1000000.001) is 1.000e-3 wide, below 1e-8 · max(|lo|, |hi|) = 1.000e-2",
    );
    assert_contains(&minimal("tune { k2 = (1e-200, 1) }"), "the lower end of `k2` = 1e-200 is below 1e-100");
}

#[test]
fn rule_rtol_in_1e_14_to_1() {
    snapshot("limits_rtol", &err(&minimal("simulate { rtol = 1e-16 }")));
    assert_contains(
        &minimal("simulate { rtol = 1 }"),
        "rtol = 1 must be below 1: a relative error of 100 % or more is no accuracy",
    );
    ok(&minimal("simulate { rtol = 1e-14 }"));
}

#[test]
fn rule_relative_tolerances_of_verify() {
    assert_contains(
        &minimal("verify { lyapunov = 1e-20 }"),
        "the relative tolerance lyapunov = 1e-20 must be in [1e-14, 1): the quantities it compares are rounded to about 10u = 1.1e-15 of their size, so a smaller tolerance judges rounding errors",
    );
    assert_contains(
        &minimal("verify { s_rate = 2 }"),
        "the relative tolerance s_rate = 2 must be in [1e-14, 1): a relative tolerance of 1 or more accepts any value",
    );
    // Absolute tolerances only have the scale window.
    ok(&minimal("verify { converged = 1e-20; v_increase = 1000 }"));
}

#[test]
fn rule_verify_samples_cap() {
    assert_contains(
        &minimal("verify { samples = 10000001 }"),
        "samples = 10000001 is above the cap of 10000000 cases per sampled claim",
    );
}

#[test]
fn rule_output_samples_cap() {
    snapshot("limits_output_step", &err(&minimal("simulate { output_step = 1e-300 }")));
    assert_contains(
        &minimal("simulate { t_end = 1e9 }"),
        "t_end / output_step = 1000000000 / 0.01 asks for 1e11 output samples, above the cap of 10000000",
    );
    // 1 / 1e-7 is 10⁷ steps: with both ends the grid has 10⁷ + 1 points, one too many.
    assert_contains(&minimal("simulate { t_end = 1; output_step = 1e-7 }"), "asks for 1e7 output samples");
    ok(&minimal("simulate { t_end = 0.9999999; output_step = 1e-7 }"));
}

#[test]
fn rule_sample_period_restarts_cap() {
    assert_contains(
        &minimal("simulate { sample_period = 1e-9 }"),
        "t_end / sample_period = 30 / 1e-9 asks for 3e10 controller updates, above the cap of 10000000: each update restarts the integrator",
    );
}

#[test]
fn rule_delay_periods_cap() {
    assert_contains(
        &minimal("simulate { sample_period = 1e-3; delay = 1000 }"),
        "delay / sample_period = 1000 / 0.001 = 1e6 periods, above the cap of 100000",
    );
}

#[test]
fn rule_layer_resolves_xi() {
    let file = dynamic_file(&adapt("diag(1, 1, 1, 1, 1, 1)", "1e-300", "relative(0.5)"), "");
    snapshot("limits_layer", &err(&file));
    // The rule in numbers: for D̄11 = 62.5 ± 31.25 the smallest layer is 9.375e-7.
    assert_contains(
        &dynamic_file(&adapt("diag(1, 1, 1, 1, 1, 1)", "(0.1, 0.1, 0.1, 9e-7, 0.1, 0.1)", "relative(0.5)"), ""),
        "the layer for D̄11 = 9e-7 is below 1e-8·(µ_M + |c|) = 1e-8·(31.25 + 62.5) = 9.375e-7: the projection's Ξ cannot be resolved in double precision",
    );
    ok(&dynamic_file(
        &adapt("diag(1, 1, 1, 1, 1, 1)", "(0.1, 0.1, 0.1, 9.4e-7, 0.1, 0.1)", "relative(0.5)"),
        "",
    ));
}

#[test]
fn rule_adaptation_gain_condition() {
    assert_contains(
        &dynamic_file(&adapt("diag(1, 1, 1, 1e9, 1, 1)", "0.1", "relative(0.5)"), ""),
        "the adaptation gain's condition number λ_max/λ_min = 1e9/1e0 = 1e9 is above 1e8",
    );
    ok(&dynamic_file(&adapt("diag(1, 1, 1, 1e8, 1, 1)", "0.1", "relative(0.5)"), ""));
}

#[test]
fn rule_inertia_ratio() {
    let model = "model { r = 0.05; b = 1e-6; a = 0.01; m_c = 4; m_w = 0.1; I_c = 0.1; I_w = 0.001; I_m = 0.001; d11 = 0.1; d22 = 0.1 }";
    let file = dynamic_file(
        &adapt("diag(1, 1, 1, 1, 1, 1)", "0.1", "relative(0.5)").replace("model = etsro", model),
        "",
    );
    assert_contains(&file, "the controller's model: M̄11·b²/M̄22 = ");
    assert_contains(&file, "is outside [1e-8, 1e8]: the wheel torques (34) add the force and torque rows, and one below 1e-8 of the other is lost in rounding");
}
