//! `safety { ... }`: the collision-avoidance filter compiled into core's
//! [`SafetySpec`] (defaults, normalised wall normals, obstacles in order), and the
//! errors of the checks that need the whole file, at their spans. The rendered
//! diagnostics are pinned in tests/diagnostics.rs (snapshots `safety_*.txt`).

mod common;
use common::{minimal, ok};

use formation_core::safety::{Obstacle, SafetySpec};
use formation_dsl::errors::ErrorKind;
use nalgebra::Vector2;

/// Two robots on parallel lines 1 m apart (r2's start `r2_start`), `extra` appended.
fn two_robots(r2_start: &str, extra: &str) -> String {
    format!(
        "formation \"t\"\npath p(s) = (s, 0)\nrobot r1 {{ path = p; start = (0, 0, 0) }}\n\
         robot r2 {{ path = p + world(0, 1); start = {r2_start} }}\n\
         controller kinematic {{ k1 = 1; k2 = 1 }}\n\
         sync {{ eps_omega = 0.1; omega0(t) = 1 }}\n{extra}"
    )
}

/// The errors of `source`.
fn errors(source: &str) -> Vec<ErrorKind> {
    match formation_dsl::compile("test.formation", source) {
        Ok(_) => panic!("expected an error for:\n{source}"),
        Err(d) => d.errors().iter().map(|e| e.kind.clone()).collect(),
    }
}

/// The one error of `source`: its message and the offset and length of its span.
fn one_error(source: &str) -> (String, usize, usize) {
    let e = errors(source);
    assert_eq!(e.len(), 1, "{e:?}");
    let span = match &e[0] {
        ErrorKind::Invalid { span, .. } | ErrorKind::Unsafe { span, .. } => *span,
        other => panic!("unexpected {other:?}"),
    };
    (e[0].to_string(), span.offset(), span.len())
}

#[test]
fn a_safety_block_compiles_into_its_spec_with_the_defaults() {
    let c = ok(&two_robots(
        "(0, 1, 0)",
        "safety {\n  radius = 0.4; gain = 2; sensing = 3\n  \
         obstacles = (circle(5, 5, 1), wall((0, -2), (0, 3)), wall((1, -1), (-3, 4)))\n}\n",
    ));
    let mut expected = SafetySpec::new(0.4);
    expected.gain = 2.0;
    expected.sensing = Some(3.0);
    expected.obstacles = vec![
        Obstacle::Circle { centre: Vector2::new(5.0, 5.0), radius: 1.0 },
        // Normals are normalised by the language.
        Obstacle::Wall { point: Vector2::new(0.0, -2.0), normal: Vector2::new(0.0, 1.0) },
        Obstacle::Wall { point: Vector2::new(1.0, -1.0), normal: Vector2::new(-0.6, 0.8) },
    ];
    let spec = c.scenario().safety().expect("a safety filter");
    assert_eq!(spec.radius, 0.4);
    assert_eq!(spec.lookahead, 0.1);
    assert_eq!(spec.omega_weight, 0.1 * 0.1);
    for (a, b) in spec.obstacles.iter().zip(&expected.obstacles) {
        match (a, b) {
            (Obstacle::Wall { normal: n, point: p }, Obstacle::Wall { normal: m, point: q }) => {
                assert_eq!(p, q);
                assert!((n - m).norm() <= 1e-15, "{n:?} vs {m:?}");
            }
            _ => assert_eq!(a, b),
        }
    }
    let mut normalised = spec.clone();
    normalised.obstacles = expected.obstacles.clone();
    assert_eq!(normalised, expected);
    // No warning: safety_radius defaults to the filter's radius.
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    assert_eq!(c.scenario().formation().safety_radius, Some(0.4));
}

#[test]
fn lookahead_sets_the_default_omega_weight_and_omega_weight_overrides_it() {
    let c = ok(&minimal("safety { radius = 1; lookahead = 0.5 }\n"));
    let s = c.scenario().safety().unwrap();
    assert_eq!((s.lookahead, s.omega_weight, s.gain, s.sensing), (0.5, 0.25, 1.0, None));
    assert!(s.obstacles.is_empty());
    let c = ok(&minimal("safety { radius = 1; lookahead = 0.5; omega_weight = 2 }\n"));
    assert_eq!(c.scenario().safety().unwrap().omega_weight, 2.0);
}

#[test]
fn obstacles_may_be_one_call_or_empty() {
    let one = ok(&minimal("safety { radius = 0.5; obstacles = circle(3, 0, 1) }\n"));
    assert_eq!(
        one.scenario().safety().unwrap().obstacles,
        vec![Obstacle::Circle { centre: Vector2::new(3.0, 0.0), radius: 1.0 }]
    );
    let none = ok(&minimal("safety { radius = 0.5; obstacles = () }\n"));
    assert!(none.scenario().safety().unwrap().obstacles.is_empty());
    // Without the block: no filter, and no safety_radius.
    let c = ok(&minimal(""));
    assert!(c.scenario().safety().is_none());
    assert_eq!(c.scenario().formation().safety_radius, None);
}

#[test]
fn the_block_on_a_dynamic_file_is_an_error_at_its_name() {
    let src = format!(
        "{}safety {{ radius = 0.5 }}\n",
        common::dynamic_file(
            "K1 = diag(25, 35); model = etsro; adapt { gain = diag(1, 1, 1, 1, 1, 1); layer = 0.1; \
             true_within = relative(0.5); initial = nominal }",
            ""
        )
    );
    let (message, at, len) = one_error(&src);
    assert_eq!((at, len), (src.rfind("safety").unwrap(), "safety".len()));
    assert!(message.contains("relative degree two"), "{message}");
}

#[test]
fn the_sampled_filter_needs_both_limits_of_every_robot() {
    let sampled = "simulate { sample_period = 0.1 }\nsafety { radius = 0.5 }\n";
    let src = two_robots("(0, 1, 0)", &format!("limits {{ v_max = 1; omega_max = 2 }}\n{sampled}"));
    ok(&src);
    // r1's own omega_max, r2 none.
    let src = two_robots("(0, 1, 0); v_max = 1", sampled)
        .replace("start = (0, 0, 0)", "start = (0, 0, 0); v_max = 1; omega_max = 1");
    let (message, at, len) = one_error(&src);
    assert_eq!((at, len), (src.rfind("safety").unwrap(), "safety".len()));
    assert!(message.contains("robot `r2` has no `omega_max`"), "{message}");
    // Continuous: no limits needed.
    ok(&two_robots("(0, 1, 0)", "safety { radius = 0.5 }\n"));
}

#[test]
fn a_start_outside_the_safe_set_is_an_error_at_the_start() {
    let src = two_robots("(0.6, 0, pi)", "safety { radius = 0.5 }\n");
    let (message, at, len) = one_error(&src);
    // The span is the start's value (with the blank after it).
    assert_eq!((at, src[at..at + len].trim()), (src.find("(0, 0, 0)").unwrap(), "(0, 0, 0)"));
    assert_eq!(
        message,
        "the start of `r1` lies outside the safety filter's safe set: its look-ahead point is 0.35 m \
         from `r2`'s, closer than R = r + 2λ = 0.75 m (h = -0.4400)"
    );
    let ErrorKind::Unsafe { other, .. } = &errors(&src)[0] else { unreachable!() };
    assert_eq!(other.offset(), src.find("(0.6, 0, pi)").unwrap());
    // Back to back the look-ahead points are 0.85 m apart: accepted.
    ok(&two_robots("(0.6, 0, 0)", "safety { radius = 0.5 }\n").replace("(0, 0, 0)", "(0, 0, pi)"));
    // Look-ahead points exactly R apart: h = 0, below the margin ε/g core asks for.
    let (m, _, _) = one_error(&two_robots("(1, 0, pi)", "safety { radius = 0.5 }\n"));
    assert!(
        m.contains("0.75 m from `r2`'s, at the limit R = r + 2λ = 0.75 m (h = 0.0000 < ε/g = 1.000e-9)"),
        "{m}"
    );
    // A smaller radius: R = 0.375, the points 0.475 apart.
    ok(&two_robots("(0.6, 0, pi)", "safety { radius = 0.25 }\n"));
}

#[test]
fn starts_near_obstacles_are_errors_at_the_start() {
    let src = minimal("safety { radius = 0.5; obstacles = (circle(5, 5, 1), wall((0, -0.2), (0, 1))) }\n");
    let (message, at, _) = one_error(&src);
    assert_eq!(at, src.find("(0, 0, 0)").unwrap());
    assert!(message.contains("0.2 m in front of obstacle 2, the wall through (0, -0.2)"), "{message}");
}

#[test]
fn safety_radius_defaults_to_the_radius_and_a_larger_one_warns() {
    let c = ok(&minimal("limits { safety_radius = 0.3 }\nsafety { radius = 0.5 }\n"));
    assert_eq!(c.scenario().formation().safety_radius, Some(0.3));
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    let c = ok(&minimal("limits { safety_radius = 0.8 }\nsafety { radius = 0.5 }\n"));
    assert_eq!(c.scenario().formation().safety_radius, Some(0.8));
    assert_eq!(c.warnings.len(), 1);
    assert!(c.warnings[0].is_warning());
    assert!(c.warnings[0].to_string().starts_with("safety_radius = 0.8 is larger"), "{}", c.warnings[0]);
}

#[test]
fn a_sampled_gain_above_one_over_the_period_is_kept_and_warned() {
    let c = ok(&minimal(
        "limits { v_max = 1; omega_max = 2 }\nsimulate { sample_period = 0.1 }\nsafety { radius = 0.5; gain = 20 }\n",
    ));
    // Core caps the rate at 1/T; the spec keeps the gain as written.
    assert_eq!(c.scenario().safety().unwrap().gain, 20.0);
    assert_eq!(c.warnings.len(), 1);
    assert!(c.warnings[0].is_warning());
    // gain · T = 1 exactly: no warning.
    let c = ok(&minimal(
        "limits { v_max = 1; omega_max = 2 }\nsimulate { sample_period = 0.1 }\nsafety { radius = 0.5; gain = 10 }\n",
    ));
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
}

#[test]
fn the_start_rule_is_cores() {
    // r2 on a grid of positions and headings near r1: the file compiles exactly when
    // core's `violations` finds none (and core's validation then accepts it).
    use formation_core::safety::barrier::{violations, Timing};
    use formation_core::Pose;
    let spec = SafetySpec::new(0.5);
    for i in 0..12 {
        for k in 0..8 {
            let x = 0.45 + 0.05 * i as f64;
            let theta = k as f64 * std::f64::consts::FRAC_PI_4;
            let poses = [Pose { x: 0.0, y: 0.0, theta: 0.0 }, Pose { x, y: 0.0, theta }];
            let src = two_robots(&format!("({x}, 0, {theta})"), "safety { radius = 0.5 }\n");
            let compiled = formation_dsl::compile("test.formation", &src);
            if violations(&spec, Timing::Continuous, &poses).is_empty() {
                assert!(compiled.is_ok(), "{}", compiled.err().unwrap().render_plain());
            } else {
                let e = errors(&src);
                assert!(matches!(e[..], [ErrorKind::Unsafe { .. }]), "{e:?}");
            }
        }
    }
}

#[test]
fn the_example_of_docs_language_md_compiles() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/language.md")).unwrap();
    let start = doc.find("```\nsafety {").expect("the example") + 4;
    let end = start + doc[start..].find("```").unwrap();
    let c = ok(&minimal(&doc[start..end]));
    let s = c.scenario().safety().unwrap();
    assert_eq!(s.obstacles.len(), 2);
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
}

#[test]
fn verify_takes_the_number_of_safety_samples_and_caps_it() {
    let base = "formation \"s\"\npath p(s) = (s, 0)\nrobot a { path = p; start = (0, 0, 0) }\n\
                controller kinematic { k1 = 1; k2 = 1 }\nsync { eps_omega = 0.1; omega0(t) = 1 }\n";
    let ok =
        formation_dsl::compile("s.formation", &format!("{base}verify {{ safety_samples = 3 }}\n")).unwrap();
    assert_eq!(ok.scenario().verify_settings().safety_samples, 3);
    let default = formation_dsl::compile("s.formation", base).unwrap();
    assert_eq!(default.scenario().verify_settings().safety_samples, 16);
    let e = formation_dsl::compile("s.formation", &format!("{base}verify {{ safety_samples = 5000 }}\n"))
        .unwrap_err();
    assert!(
        e.to_string().contains("safety_samples = 5000 is above the cap of 1000 random starts (each is a whole filtered simulation)"),
        "{e}"
    );
}
