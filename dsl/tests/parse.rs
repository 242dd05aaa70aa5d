//! The syntax of docs/language.md: the Fig. 4 file verbatim, the examples, precedence,
//! newline rules and comments.

mod common;
use common::{err, file_with_path, minimal, ok};
use formation_core::Path;

fn constant(expr: &str) -> f64 {
    let c = ok(&minimal(&format!("simulate {{ t_end = {expr} }}\n")));
    c.scenario().simulation().t_end
}

fn x_at(expr: &str, s: f64) -> f64 {
    let c = ok(&file_with_path(expr, "0"));
    c.scenario().formation().robots[0].path.derivatives(s, 0)[0].x
}

#[test]
fn fig4_verbatim_from_dsl_md() {
    let c = ok(include_str!("fig4.formation"));
    let f = c.scenario().formation();
    assert_eq!(f.name, "fig4");
    assert_eq!(f.robots.len(), 3);
    let names: Vec<&str> = f.robots.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["r1", "r2", "r3"]);
    let r2 = &f.robots[1];
    assert_eq!((r2.start.x, r2.start.y), (-3.5, -1.0));
    assert!((r2.start.theta - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    assert_eq!(r2.s_start, 2.0);
    assert_eq!((r2.gains.k1, r2.gains.k2, r2.gains.gamma), (150.0, 70.0, 1.0));
    assert_eq!(f.sync.eps_omega, 0.12);
    assert_eq!((f.sync.kappa1, f.sync.kappa2, f.sync.kappa3), (0.5, 2.0, 0.5));
    assert_eq!(f.sync.weights, formation_core::Weights::IDENTITY);
    assert_eq!(f.sync.s0_start, 2.0);
    assert_eq!(f.sync.omega0.value(3.0), 5.0);
    let sim = c.scenario().simulation();
    assert_eq!((sim.t_end, sim.output_step), (30.0, 0.01));
    assert!(c.warnings.is_empty(), "0.12 < 5 * 0.5 * 0.5");
    // r2 = centre + (0, -1): ξ(s) = (0.1 s − 3.5, 0.5 cos(0.1 s) − 1)
    let s = 7.0;
    let d = r2.path.derivatives(s, 3);
    assert!((d[0].x - (0.1 * s - 3.5)).abs() < 1e-14);
    assert!((d[0].y - (0.5 * (0.1 * s).cos() - 1.0)).abs() < 1e-14);
    assert!((d[1].y + 0.05 * (0.1 * s).sin()).abs() < 1e-15);
    assert!((d[3].y - 0.0005 * (0.1 * s).sin()).abs() < 1e-15);
    assert_eq!(c.derivatives_text(1, 1), ("0.1".to_string(), "-0.05*sin(0.1*s)".to_string()));
    // default s_range: [2, 2 + (5 + 0.12) * 30]
    let (lo, hi) = c.scenario().default_s_range();
    assert_eq!(lo, 2.0);
    assert!((hi - (2.0 + 5.12 * 30.0)).abs() < 1e-9);
}

#[test]
fn every_example_compiles() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples");
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.extension().and_then(|e| e.to_str()) != Some("formation") {
            continue;
        }
        let src = std::fs::read_to_string(&path).unwrap();
        match formation_dsl::compile(&path.display().to_string(), &src) {
            Ok(c) => {
                assert!(!c.scenario().formation().robots.is_empty());
                assert_eq!(
                    c.scenario().dynamics().is_some(),
                    src.contains("controller dynamic"),
                    "{}",
                    path.display()
                );
            }
            Err(d) => panic!("{}", d.render_plain()),
        }
    }
}

#[test]
fn power_binds_tighter_than_unary_minus() {
    assert_eq!(constant("-2^2 + 10"), 6.0); // -4 + 10
    assert_eq!(constant("(-2)^2"), 4.0);
    assert_eq!(constant("2^-1"), 0.5);
}

#[test]
fn power_is_right_associative() {
    assert_eq!(constant("2^3^2"), 512.0);
    assert_eq!(constant("(2^3)^2"), 64.0);
}

#[test]
fn usual_precedence_and_left_associativity() {
    assert_eq!(constant("1 + 2*3"), 7.0);
    assert_eq!(constant("10 - 4 - 3"), 3.0);
    assert_eq!(constant("16/4/2"), 2.0);
    assert_eq!(constant("-3*-2"), 6.0);
    assert_eq!(constant("2*-2^2 + 9"), 1.0);
    assert_eq!(constant("1e1 + .5 + 2."), 12.5);
}

#[test]
fn functions_of_the_path_parameter() {
    let s = 0.7f64;
    assert!((x_at("atan2(s, 2) + sqrt(s) + ln(s)", s) - (s.atan2(2.0) + s.sqrt() + s.ln())).abs() < 1e-15);
    assert!((x_at("s^1.5", s) - s.powf(1.5)).abs() < 1e-15);
    assert!((x_at("pi*e", s) - std::f64::consts::PI * std::f64::consts::E).abs() < 1e-15);
}

#[test]
fn fn_definitions_are_inlined() {
    let c = ok(&minimal("").replace(
        "path p(s) = (s, 0)",
        "const k = 3\nfn sq(x) = x*x\nfn f(a, b) = k*sq(a) - b\npath p(s) = (f(s, 1), sq(sin(s)))",
    ));
    let d = c.scenario().formation().robots[0].path.derivatives(0.5, 1);
    assert!((d[0].x - (3.0 * 0.25 - 1.0)).abs() < 1e-15);
    assert!((d[1].x - 3.0).abs() < 1e-15);
    assert!((d[0].y - 0.5f64.sin().powi(2)).abs() < 1e-15);
}

#[test]
fn semicolons_and_newlines_separate_items_and_settings() {
    let one_line = "formation \"t\"; path p(s) = (s, 0); robot r { path = p; start = (0, 0, 0) }; \
                    controller kinematic { k1 = 1; k2 = 1 }; sync { eps_omega = 0.1; omega0(t) = 1 }";
    ok(one_line);
    let spread = "\n\nformation \"t\"\n\npath p(s) = (s, 0)\nrobot r {\n  path = p\n\n  start = (0, 0, 0)\n}\n\
                  controller kinematic {\n k1 = 1\n k2 = 1\n}\nsync {\n eps_omega = 0.1\n omega0(t) = 1\n}\n\n";
    ok(spread);
}

#[test]
fn expressions_continue_across_lines_only_inside_parentheses() {
    let c = ok(&minimal("").replace("path p(s) = (s, 0)", "path p(s) = (s +\n  1,\n  2*(s\n - 1))"));
    let d = c.scenario().formation().robots[0].path.derivatives(3.0, 0);
    assert_eq!((d[0].x, d[0].y), (4.0, 4.0));
    let e = err(&minimal("const a = 1 +\n 2\n"));
    assert!(e.contains("expected an expression after `+`"), "{e}");
}

#[test]
fn comments_run_to_the_end_of_the_line_anywhere() {
    let src =
        "// leading comment\nformation \"t\" // name\npath p(s) = (s, // x\n  0) // y (with a ) in it\n\
               robot r { path = p; start = (0, 0, 0) } // robot\ncontroller kinematic { k1 = 1; k2 = 1 }\n\
               sync { eps_omega = 0.1 // Γ\n omega0(t) = 1 }\n// trailing";
    ok(src);
}

#[test]
fn robot_settings_and_optional_blocks() {
    let c = ok(&minimal(
        "robot q { path = (s, 1); start = (0, 1, 0); s = 3; k1 = 5; gamma = 2; v_max = 1; \
         start_box = ((-1, 1), (0, 2), (-0.1, 0.1)) }\n\
         limits { v_max = 2; omega_max = 3; safety_radius = 0.2 }\n\
         simulate { t_end = 10; method = implicit; sample_period = 0.05; delay = 0.01; noise = (0.01, 0.001); seed = 7 }\n\
         verify { samples = 500; seed = 3; s_range = (-1, 100); lyapunov_tol = 1e-6 }\n\
         tune { k1 = (0.1, 10); margin = 0.01 }\n",
    ));
    let q = &c.scenario().formation().robots[1];
    assert_eq!((q.s_start, q.gains.k1, q.gains.k2, q.gains.gamma), (3.0, 5.0, 1.0, 2.0));
    assert_eq!(q.limits.v_max, Some(1.0));
    assert_eq!(q.limits.omega_max, Some(3.0));
    assert_eq!(c.scenario().formation().robots[0].limits.v_max, Some(2.0));
    assert_eq!(c.scenario().formation().safety_radius, Some(0.2));
    assert_eq!(c.scenario().start_box(1), Some([(-1.0, 1.0), (0.0, 2.0), (-0.1, 0.1)]));
    assert_eq!(c.scenario().start_box(0), None);
    assert_eq!(c.scenario().simulation().method, formation_core::Method::Implicit);
    let sampled = c.scenario().sampled().expect("sampled-data control");
    assert_eq!((sampled.period, sampled.delay), (0.05, 0.01));
    assert_eq!(sampled.noise, Some((0.01, 0.001)));
    assert_eq!(sampled.seed, 7);
    let v = c.scenario().verify_settings();
    assert_eq!((v.samples, v.seed, v.s_range), (500, 3, Some((-1.0, 100.0))));
    assert_eq!(v.tolerances.get("lyapunov_tol"), Some(&1e-6));
    assert_eq!(c.scenario().tune_settings().k1, Some((0.1, 10.0)));
    assert_eq!(c.scenario().tune_settings().margin, Some(0.01));
    assert_eq!(c.scenario().s_range(), (-1.0, 100.0));
}

#[test]
fn sampled_control_takes_delay_and_seed_zero_unless_written() {
    use formation_core::plant::SampledControl;
    let src = minimal("simulate { sample_period = 0.05; noise = (0.01, 0) }\n");
    let c = ok(&src);
    let expected = SampledControl { period: 0.05, delay: 0.0, noise: Some((0.01, 0.0)), seed: 0 };
    assert_eq!(c.scenario().sampled(), Some(&expected));
    assert_eq!((c.source.delay, c.source.seed), (None, None));
    // The spans say what the file writes (`check --json` shows the rest as null).
    let src = minimal("simulate { sample_period = 0.05; delay = 0.01; seed = 3 }\n");
    let c = ok(&src);
    let expected = SampledControl { period: 0.05, delay: 0.01, noise: None, seed: 3 };
    assert_eq!(c.scenario().sampled(), Some(&expected));
    let text = |span: Option<formation_dsl::ast::Span>| span.map(|s| src[s.start..s.end].trim().to_string());
    assert_eq!(text(c.source.delay).as_deref(), Some("0.01"));
    assert_eq!(text(c.source.seed).as_deref(), Some("3"));
    // Without `sample_period` the control is continuous: noise and seed do nothing.
    let c = ok(&minimal("simulate { noise = (0.1, 0.1); seed = 2 }\n"));
    assert_eq!(c.scenario().sampled(), None);
}

#[test]
fn defaults_follow_dsl_md() {
    let c = ok(&minimal(""));
    let f = c.scenario().formation();
    assert_eq!(f.robots[0].gains.gamma, 1.0);
    assert_eq!((f.sync.kappa1, f.sync.kappa2, f.sync.kappa3), (0.0, 0.0, 0.0));
    assert_eq!(f.sync.s0_start, 0.0);
    assert_eq!(*c.scenario().simulation(), formation_core::SimulationSettings::default());
    let v = c.scenario().verify_settings();
    assert_eq!((v.samples, v.seed), (10_000, 0));
}
