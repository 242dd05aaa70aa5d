//! ω₀ > 0 on [0, t_end] is proved by branch and bound, not sampled (issue 12), and a
//! start must lie in its start box.

mod common;

use formation_dsl::omega0::Positivity;
use formation_dsl::ErrorKind;

fn with_omega0(omega0: &str, t_end: f64) -> String {
    common::minimal("")
        .replace("omega0(t) = 1", &format!("omega0(t) = {omega0}"))
        .replace("sync {", &format!("simulate {{ t_end = {t_end} }}\nsync {{"))
}

fn errors(src: &str) -> Vec<String> {
    match formation_dsl::compile("test.formation", src) {
        Ok(_) => Vec::new(),
        Err(d) => d.errors().iter().map(|e| e.to_string()).collect(),
    }
}

#[test]
fn a_dip_between_sample_points_is_an_error_at_omega0() {
    // Negative only within ~3e-3 of t = 50.005: a 10,001-point grid on [0, 100] misses it.
    let src = with_omega0("1 - 50*exp(-1e6*(t - 50.005)^2)", 100.0);
    let e = errors(&src);
    assert_eq!(e.len(), 1, "{e:?}");
    assert!(e[0].starts_with("omega0(t) must be positive on [0, t_end], but omega0(50.00"), "{}", e[0]);
    assert!(e[0].contains("(interval bound)"), "{}", e[0]);
    let d = formation_dsl::compile("test.formation", &src).unwrap_err();
    let span = match &d.errors()[0].kind {
        ErrorKind::Invalid { span, .. } => *span,
        other => panic!("{other:?}"),
    };
    assert!(src[span.offset()..].starts_with("1 - 50*exp"), "the error points at the body of omega0");
}

#[test]
fn a_positive_omega0_is_proved_and_a_tiny_margin_is_a_warning() {
    let c = formation_dsl::compile("ok.formation", &with_omega0("2 + sin(t)", 30.0)).unwrap();
    assert_eq!(c.scenario().omega0_bounds().positive, Positivity::Proved);
    assert!(c.warnings.is_empty());
    // 1 + 1e20 (sin² + cos² − 1) is 1, but the rounding of sin² + cos² − 1 (a few 1e-16),
    // magnified, hides its sign from the interval bound: undecided, a warning.
    let src = with_omega0("1 + 1e20*(sin(t)^2 + cos(t)^2 - 1)", 30.0);
    let c = formation_dsl::compile("undecided.formation", &src)
        .unwrap_or_else(|d| panic!("{}", d.render_plain()));
    assert!(
        matches!(c.scenario().omega0_bounds().positive, Positivity::Undecided { .. }),
        "{:?}",
        c.scenario().omega0_bounds()
    );
    let w: Vec<String> = c.warnings.iter().map(|w| w.to_string()).collect();
    assert!(
        w.iter().any(|w| w.starts_with("omega0(t) > 0 on [0, 30] is not proved: inf omega0 is in [")),
        "{w:?}"
    );
}

#[test]
fn a_start_outside_its_box_is_an_error_at_the_start() {
    let src = common::minimal("").replacen(
        "start = (0, 0, 0)",
        "start = (0, 3, 0); start_box = ((-1, 1), (-1, 1), (-0.5, 0.5))",
        1,
    );
    assert!(src.contains("start_box"), "the fixture changed: {src}");
    let e = errors(&src);
    assert_eq!(e, ["robot `r` starts outside its start_box: y = 3 is not in [-1, 1]"], "{src}");
    let inside = src.replace("start = (0, 3, 0)", "start = (0, 0.5, 0)");
    assert!(errors(&inside).is_empty());
}

#[test]
fn an_undefined_omega0_is_an_error() {
    let e = errors(&with_omega0("sqrt(t - 5) + 1", 30.0));
    assert!(e.iter().any(|e| e == "omega0(t) must be finite on [0, t_end], but omega0(0) = NaN"), "{e:?}");
}
