//! Every kind of input error, rendered plain (file:line:column, the line, the
//! underline, the message), pinned by snapshots in tests/snapshots/.

mod common;
use common::{err, minimal, snapshot};

fn check(name: &str, source: &str) {
    snapshot(name, &err(source));
}

#[test]
fn syntax_expected_equals_after_key() {
    check("syntax_expected_eq", &minimal("").replace("k1 = 1", "k1 1"));
}

#[test]
fn syntax_missing_expression() {
    check("syntax_missing_expr", &minimal("const a = \n"));
}

#[test]
fn syntax_two_values_on_one_line() {
    check("syntax_two_values", &minimal("const a = 1 2\n"));
}

#[test]
fn syntax_file_must_start_with_formation() {
    check("syntax_no_formation", "const a = 1\n");
}

#[test]
fn syntax_unclosed_parenthesis() {
    check("syntax_unclosed", &minimal("const a = (1 + 2\nconst b = 3\n"));
}

#[test]
fn syntax_expression_does_not_continue_outside_parentheses() {
    check("syntax_newline_outside_parens", &minimal("const a = 1 +\n  2\n"));
}

#[test]
fn number_not_finite() {
    check("number_not_finite", &minimal("const big = 1e999\n"));
}

#[test]
fn unknown_name_with_suggestion() {
    check(
        "unknown_name",
        "formation \"t\"\nconst amp = 0.5\npath p(s) = (s, ampp*sin(s))\n\
         robot r { path = p; start = (0, 0, 0) }\ncontroller kinematic { k1 = 1; k2 = 1 }\n\
         sync { eps_omega = 0.1; omega0(t) = 1 }\n",
    );
}

#[test]
fn unknown_function_with_suggestion() {
    check("unknown_function", &minimal("const a = sinn(1)\n"));
}

#[test]
fn unknown_setting_with_suggestion() {
    check("unknown_setting", &minimal("simulate { t_edn = 3 }\n"));
}

#[test]
fn unknown_block_with_suggestion() {
    check("unknown_block", &minimal("simulat { t_end = 3 }\n"));
}

#[test]
fn wrong_number_of_arguments() {
    check("arity", &minimal("const a = atan2(1)\nfn f(x, y) = x*y\nconst b = f(1)\n"));
}

#[test]
fn duplicate_robot() {
    check("duplicate_robot", &minimal("robot r { path = p; start = (1, 0, 0) }\n"));
}

#[test]
fn duplicate_path() {
    check("duplicate_path", &minimal("path p(s) = (s, 1)\n"));
}

#[test]
fn missing_robot() {
    check(
        "missing_robot",
        "formation \"t\"\ncontroller kinematic { k1 = 1; k2 = 1 }\nsync { eps_omega = 0.1; omega0(t) = 1 }\n",
    );
}

#[test]
fn missing_sync() {
    check(
        "missing_sync",
        "formation \"t\"\npath p(s) = (s, 0)\nrobot r { path = p; start = (0, 0, 0) }\n\
         controller kinematic { k1 = 1; k2 = 1 }\n",
    );
}

#[test]
fn robot_without_path_or_start() {
    check(
        "robot_missing_items",
        "formation \"t\"\nrobot r { s = 1 }\ncontroller kinematic { k1 = 1; k2 = 1 }\n\
         sync { eps_omega = 0.1; omega0(t) = 1 }\n",
    );
}

#[test]
fn missing_gain_and_eps_omega() {
    check(
        "missing_gain",
        "formation \"t\"\npath p(s) = (s, 0)\nrobot r { path = p; start = (0, 0, 0) }\n\
         controller kinematic { k1 = 1 }\nsync { omega0(t) = 1 }\n",
    );
}

#[test]
fn values_out_of_range_are_reported_together() {
    check(
        "out_of_range",
        "formation \"t\"\npath p(s) = (s, 0)\nrobot r { path = p; start = (0, 0, 0) }\n\
         controller kinematic { k1 = -1; k2 = 1; gamma = 0 }\n\
         sync { eps_omega = 0.1; omega0(t) = 1; kappa1 = 1.2; kappa2 = -1; weights = diag(1, -2, 1) }\n\
         simulate { t_end = 0; rtol = -1 }\n",
    );
}

#[test]
fn builtin_names_cannot_be_redefined() {
    check("redefined", &minimal("const pi = 3\nconst s = 1\n"));
}

#[test]
fn s_in_omega0_and_t_in_path() {
    check(
        "wrong_variable",
        "formation \"t\"\npath p(s) = (s, t)\nrobot r { path = p; start = (0, 0, 0) }\n\
         controller kinematic { k1 = 1; k2 = 1 }\nsync { eps_omega = 0.1; omega0(t) = 1 + s }\n",
    );
}

#[test]
fn fn_uses_only_its_parameters_and_consts() {
    check("fn_scope", &minimal("fn f(x) = x + s\nfn g(x) = x + y\n"));
}

#[test]
fn s_range_must_contain_start_parameters() {
    check("s_range", &minimal("verify { s_range = (1, 10) }\n"));
}

#[test]
fn omega0_must_be_positive() {
    check("omega0_positive", &minimal("").replace("omega0(t) = 1", "omega0(t) = 1 - t"));
}

#[test]
fn delay_needs_sample_period() {
    check("delay", &minimal("simulate { delay = 0.1 }\n"));
}

/// A two-robot EtsRo file; `controller` replaces the controller's body after the gains,
/// `robot2` is added to the second robot's settings.
fn etsro(controller: &str, robot2: &str) -> String {
    format!(
        "formation \"t\"\npath p(s) = (s, 0)\nrobot r1 {{ path = p; start = (0, 0, 0) }}\n\
         robot r2 {{ path = p + world(0, 1); start = (0, 1, 0){robot2} }}\n\
         controller dynamic {{\n  k1 = 1; k2 = 1\n{controller}\n}}\n\
         sync {{ eps_omega = 0.1; omega0(t) = 1 }}\n"
    )
}

/// The usual controller body with `adapt`'s entries replaced where given.
fn etsro_adapt(replace: &[(&str, &str)]) -> String {
    let mut adapt = "  adapt {\n    gain = diag(1, 1, 1, 1, 1, 1)\n    layer = 0.1\n    \
                     true_within = relative(0.5)\n    initial = nominal\n  }"
        .to_string();
    for (a, b) in replace {
        adapt = adapt.replace(a, b);
    }
    format!("  K1 = diag(25, 35); model = etsro\n{adapt}")
}

#[test]
fn dynamic_true_model_outside_true_within() {
    check(
        "dynamic_true_outside",
        &etsro(&etsro_adapt(&[("relative(0.5)", "relative(0.05)")]), "\n  model { d11 = 0.06; d22 = 0.06 }"),
    );
}

#[test]
fn dynamic_shared_model_outside_absolute_bounds() {
    check(
        "dynamic_shared_outside",
        &etsro(
            &etsro_adapt(&[
                (
                    "relative(0.5)",
                    "absolute((0.046, 0.01), (9, 0.5), (0.09, 0.01), (62.5, 5), (0, 1), (0.625, 0.1))",
                ),
                ("initial = nominal", "initial = (0.046, 9, 0.09, 62.5, 0, 0.625)"),
            ]),
            "",
        ),
    );
}

#[test]
fn dynamic_initial_estimate_outside_projection_set() {
    check(
        "dynamic_initial_outside",
        &etsro(&etsro_adapt(&[("initial = nominal", "initial = (0.046, 20, 0.09, 62.5, 0, 0.625)")]), ""),
    );
}

#[test]
fn dynamic_model_parameters_out_of_range() {
    check(
        "dynamic_model_ranges",
        &etsro(
            &etsro_adapt(&[]).replace(
                "model = etsro",
                "model {\n    r = 0; b = 0.1; a = -0.02; m_c = -2.3; m_w = 0.28\n    \
                 I_c = 0.01; I_w = 0; I_m = 0.002; d11 = -0.05; d22 = 0\n  }",
            ),
            "",
        ),
    );
}

#[test]
fn dynamic_k1_out_of_range_and_wrong_form() {
    check(
        "dynamic_k1",
        &etsro(&etsro_adapt(&[]).replace("K1 = diag(25, 35)", "K1 = diag(0, -35)"), "; K1 = diag(3)"),
    );
}

#[test]
fn dynamic_layer_and_relative_radius_out_of_range() {
    check(
        "dynamic_layer_relative",
        &etsro(
            &etsro_adapt(&[
                ("layer = 0.1", "layer = (0.1, 0.1, 0, 0.1, 0.1, 0.1)"),
                ("relative(0.5)", "relative(-0.1)"),
            ]),
            "",
        ),
    );
}

#[test]
fn dynamic_gain_not_symmetric() {
    let m = "matrix((1, 0.5, 0, 0, 0, 0), (0.4, 1, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0),\n           \
             (0, 0, 0, 1, 0, 0), (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, 1))";
    check("dynamic_gain_not_symmetric", &etsro(&etsro_adapt(&[("diag(1, 1, 1, 1, 1, 1)", m)]), ""));
}

#[test]
fn dynamic_gain_not_positive_definite() {
    let m = "matrix((1, 2, 0, 0, 0, 0), (2, 1, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0),\n           \
             (0, 0, 0, 1, 0, 0), (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, 1))";
    check("dynamic_gain_not_pd", &etsro(&etsro_adapt(&[("diag(1, 1, 1, 1, 1, 1)", m)]), ""));
}

#[test]
fn dynamic_wrong_tuple_lengths() {
    check(
        "dynamic_tuple_lengths",
        &etsro(
            &etsro_adapt(&[
                ("diag(1, 1, 1, 1, 1, 1)", "diag(1, 1, 1, 1, 1)"),
                ("layer = 0.1", "layer = (0.1, 0.1, 0.1)"),
                ("initial = nominal", "initial = (0.05, 9, 0.1, 60, 0)"),
            ]),
            "; nu0 = (0.1, 0, 0)",
        ),
    );
}

#[test]
fn dynamic_wrong_lengths_in_absolute_and_matrix() {
    let m = "matrix((1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0), (0, 0, 1, 0, 0, 0),\n           \
             (0, 0, 0, 1, 0, 0), (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, 1))";
    check(
        "dynamic_lengths_absolute_matrix",
        &etsro(
            &etsro_adapt(&[
                ("diag(1, 1, 1, 1, 1, 1)", m),
                ("relative(0.5)", "absolute((0.046, 0.01), (9, 0.5), (0.09, 0.01), (62.5, 5), (0, 1))"),
            ]),
            "",
        ),
    );
}

#[test]
fn dynamic_unknown_model_name() {
    check(
        "dynamic_model_name",
        &etsro(&etsro_adapt(&[]).replace("model = etsro", "model = etsr"), "; model = ideal"),
    );
}

#[test]
fn dynamic_unknown_keys_in_model_and_adapt() {
    check(
        "dynamic_unknown_keys",
        &etsro(&etsro_adapt(&[("gain =", "gian =")]), "\n  model { I_W = 0.006; damping = 1 }"),
    );
}

#[test]
fn dynamic_missing_required_items() {
    check(
        "dynamic_missing",
        "formation \"t\"\npath p(s) = (s, 0)\nrobot r { path = p; start = (0, 0, 0) }\n\
         controller dynamic { k1 = 1 }\nsync { eps_omega = 0.1; omega0(t) = 1 }\n",
    );
}

#[test]
fn dynamic_missing_keys_in_model_and_adapt() {
    check(
        "dynamic_missing_keys",
        &etsro(
            "  K1 = diag(25, 35)\n  model { r = 0.04; b = 0.1; a = 0.02; m_c = 2.3; m_w = 0.28; I_c = 0.01 }\n  \
             adapt { gain = diag(1, 1, 1, 1, 1, 1); initial = nominal }",
            "",
        ),
    );
}

#[test]
fn dynamic_keys_in_a_kinematic_file() {
    check(
        "dynamic_keys_in_kinematic",
        "formation \"t\"\npath p(s) = (s, 0)\n\
         robot r { path = p; start = (0, 0, 0); nu0 = (0.1, 0); model = etsro }\n\
         controller kinematic { k1 = 1; k2 = 1; K1 = diag(1, 2) }\n\
         sync { eps_omega = 0.1; omega0(t) = 1 }\n",
    );
}

#[test]
fn dynamic_bad_forms() {
    check(
        "dynamic_bad_forms",
        &etsro(
            &etsro_adapt(&[
                ("diag(1, 1, 1, 1, 1, 1)", "identity"),
                ("relative(0.5)", "0.5"),
                ("initial = nominal", "initial = nominal + 1"),
            ])
            .replace("K1 = diag(25, 35)", "K1 = 25"),
            "",
        ),
    );
}

#[test]
fn too_deep_nesting() {
    let deep = format!("const a = {}1{}\n", "(".repeat(300), ")".repeat(300));
    check("too_deep", &minimal(&deep));
}

#[test]
fn bad_robot_path_form() {
    check("bad_robot_path", &minimal("robot q { path = p * 2; start = (0, 0, 0) }\n"));
}

#[test]
fn gain_condition_is_a_warning_not_an_error() {
    let c = common::ok(&minimal("").replace("eps_omega = 0.1", "eps_omega = 2"));
    assert_eq!(c.warnings.len(), 1);
    assert!(c.warnings[0].is_warning());
    snapshot("gain_condition_warning", &c.warnings[0].render_plain());
}

// ---- issue 13: delimiters, byte-order mark, duplicates, did-you-mean and hints ----

#[test]
fn unclosed_brace_is_blamed_where_it_opens() {
    // Was "expected a name or `}` after `}`" at the end of the file.
    let src = minimal("").replace(
        "controller kinematic { k1 = 1; k2 = 1 }\n",
        "controller kinematic {\n  k1 = 1; k2 = 1\nsimulate { t_end = 3 }\n",
    );
    check("syntax_unclosed_brace", &src);
}

#[test]
fn a_byte_order_mark_is_skipped() {
    common::ok(&format!("\u{feff}{}", minimal("")));
}

#[test]
fn duplicate_robot_header_points_at_the_redefinition() {
    let text = err(&minimal("robot r { path = p; start = (1, 0, 0) }\n"));
    // The header's line:column is the second `r` (line 6), not the first (line 3).
    assert!(text.contains("[test.formation:6:7]"), "{text}");
}

#[test]
fn unknown_short_key_suggests_without_a_cascade() {
    // `kl` → `k1`, and no second error "`controller kinematic` has no `k1`".
    let src = minimal("").replace("k1 = 1", "kl = 1");
    check("unknown_short_key", &src);
}

#[test]
fn misspelt_item_word_suggests_the_keyword() {
    let src = minimal("").replace("controller kinematic", "controler kinematic");
    check("misspelt_item", &src);
}

#[test]
fn python_power_and_hash_comment_get_hints() {
    let pow = err(&minimal("const a = 2**2\n"));
    assert!(pow.contains("powers are written with `^`"), "{pow}");
    let hash = err(&minimal("const a = 2 # two\n"));
    assert!(hash.contains("comments begin with `//`"), "{hash}");
}

#[test]
fn abs_says_why_kinked_functions_are_excluded() {
    check("kinked_function", &minimal("const a = abs(-1)\n"));
}

#[test]
fn verify_samples_zero_is_a_positioned_error() {
    let text = err(&minimal("verify { samples = 0 }\n"));
    assert!(text.contains("samples must be a positive integer, got 0"), "{text}");
    assert!(text.contains("[test.formation:6:20]"), "{text}");
}

/// The warnings of a file that compiles, rendered plain, one after another.
fn warnings(source: &str) -> String {
    common::ok(source).warnings.iter().map(|w| w.render_plain()).collect()
}

#[test]
fn start_angle_beyond_two_pi_warns_degrees() {
    let text = warnings(&minimal("").replace("start = (0, 0, 0)", "start = (0, 0, 90)"));
    snapshot("warning_degrees", &text);
    // 2π itself is a radian angle: no warning.
    assert!(warnings(&minimal("").replace("start = (0, 0, 0)", "start = (0, 0, 2*pi)")).is_empty());
}

#[test]
fn coincident_starts_warn_at_both_robots() {
    let text = warnings(&minimal("robot q { path = p; start = (0, 0, 1) }\n"));
    snapshot("warning_coincident", &text);
}

#[test]
fn path_not_regular_at_the_start_names_assumption_1() {
    let src = minimal("").replace("path p(s) = (s, 0)", "path p(s) = (s^3, s^2)");
    let text = warnings(&src);
    snapshot("warning_not_regular", &text);
    // Regular at another start parameter: no warning.
    let moved = src.replace("start = (0, 0, 0) }", "start = (0, 0, 0); s = 1 }");
    assert!(warnings(&moved).is_empty(), "{}", warnings(&moved));
}

#[test]
fn plot_shape_unknown_robot() {
    check(
        "plot_shape_unknown_robot",
        &minimal("robot q { path = p; start = (1, 1, 0) }\nplot { shape = (r, qq) }\n"),
    );
}

#[test]
fn plot_shape_fewer_than_two_names() {
    check("plot_shape_one_name", &minimal("plot { shape = (r) }\n"));
}

#[test]
fn plot_shape_not_a_name() {
    check("plot_shape_not_a_name", &minimal("plot { shape = (r, 2) }\n"));
}

#[test]
fn plot_unknown_setting() {
    check("plot_unknown_setting", &minimal("plot { shpae = (r, r) }\n"));
}

#[test]
fn plot_shape_orders_the_robots_and_may_close() {
    let c = common::ok(&minimal("robot q { path = p; start = (1, 1, 0) }\nplot { shape = (q, r, q) }\n"));
    assert_eq!(c.plot.shape, Some(vec![1, 0, 1]));
    assert_eq!(common::ok(&minimal("")).plot.shape, None);
}

// ---- `safety { ... }`: the collision-avoidance filter ----

/// Two robots on parallel lines 1 m apart, `extra` appended.
fn two_robots(r2_start: &str, extra: &str) -> String {
    format!(
        "formation \"t\"\npath p(s) = (s, 0)\nrobot r1 {{ path = p; start = (0, 0, 0) }}\n\
         robot r2 {{ path = p + world(0, 1); start = {r2_start} }}\n\
         controller kinematic {{ k1 = 1; k2 = 1 }}\n\
         sync {{ eps_omega = 0.1; omega0(t) = 1 }}\n{extra}"
    )
}

#[test]
fn safety_without_radius() {
    check("safety_missing_radius", &minimal("safety { lookahead = 0.1 }\n"));
}

#[test]
fn safety_unknown_key_and_duplicate() {
    check("safety_unknown_key", &minimal("safety { radius = 0.5; lookahed = 0.1; radius = 0.6 }\n"));
}

#[test]
fn safety_values_out_of_range() {
    check(
        "safety_ranges",
        &minimal("safety { radius = 0; lookahead = -1; gain = 1e-101; omega_weight = 0; sensing = 1e101 }\n"),
    );
}

#[test]
fn safety_bad_obstacles() {
    check(
        "safety_obstacles",
        &minimal(
            "safety {\n  radius = 0.5\n  obstacles = (circel(1, 2, 3), circle(1, 2), circle(1, 2, 0),\n    \
             wall((0, 0), (0, 0)), wall((0, 0), (1e-101, 0)), wall(1, (0, 1)), (1, 2), square(1))\n}\n",
        ),
    );
}

#[test]
fn safety_on_a_dynamic_file() {
    check("safety_dynamic", &format!("{}safety {{ radius = 0.5 }}\n", etsro(&etsro_adapt(&[]), "")));
}

#[test]
fn safety_sampled_without_limits() {
    check(
        "safety_sampled_limits",
        &two_robots(
            "(0, 1, 0)",
            "limits { v_max = 1 }\nsimulate { sample_period = 0.1 }\nsafety { radius = 0.5 }\n",
        ),
    );
}

#[test]
fn safety_start_too_close_to_another_robot() {
    check("safety_start_pair", &two_robots("(0.6, 0, pi)", "safety { radius = 0.5 }\n"));
}

#[test]
fn safety_start_near_and_inside_a_circle() {
    let near = minimal("safety { radius = 0.5; obstacles = circle(0.7, 0, 0.3) }\n");
    check("safety_start_circle", &near);
    let inside = minimal("safety { radius = 0.5; obstacles = (circle(5, 5, 1), circle(0.1, 0, 0.3)) }\n");
    check("safety_start_inside_circle", &inside);
}

#[test]
fn safety_start_near_and_behind_a_wall() {
    let near = minimal("safety { radius = 0.5; obstacles = wall((0, -0.2), (0, 2)) }\n");
    check("safety_start_wall", &near);
    let behind = minimal("safety { radius = 0.5; obstacles = wall((0.5, 0), (-1, 0)) }\n")
        .replace("start = (0, 0, 0)", "start = (1, 0, pi)");
    check("safety_start_behind_wall", &behind);
}

#[test]
fn safety_warnings() {
    // A safety_radius above the filter's radius.
    snapshot(
        "safety_warning_radius",
        &warnings(&minimal("limits { safety_radius = 0.8 }\nsafety { radius = 0.5 }\n")),
    );
    // gain · sample_period > 1: capped at 1/T, at the gain; at sample_period when the
    // gain is the default.
    let limits = "limits { v_max = 1; omega_max = 2 }\n";
    snapshot(
        "safety_warning_gain",
        &warnings(&minimal(&format!(
            "{limits}simulate {{ sample_period = 0.1 }}\nsafety {{ radius = 0.5; gain = 20 }}\n"
        ))),
    );
    snapshot(
        "safety_warning_gain_default",
        &warnings(&minimal(&format!(
            "{limits}simulate {{ sample_period = 2; t_end = 10 }}\nsafety {{ radius = 0.5 }}\n"
        ))),
    );
    // With noise the filter runs, but nothing is proved.
    snapshot(
        "safety_warning_noise",
        &warnings(&minimal(&format!(
            "{limits}simulate {{ sample_period = 0.1; noise = (0.01, 0.01) }}\nsafety {{ radius = 0.5 }}\n"
        ))),
    );
}
