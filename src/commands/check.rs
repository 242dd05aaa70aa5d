//! `formation check FILE [--show-derivatives] [--json]`: what the file builds — robots,
//! paths, desired speeds, the controller (kinematic gains, or K1, model and adaptation),
//! limits, the sync law and (21), simulation and sampled-data settings.

use std::path::Path;

use formation_dsl::Compiled;
use serde_json::json;

use super::{print_warnings, report_config_error, write_text};
use crate::config;
use crate::exit;

/// Robots listed one by one in the summary.
const SUMMARY_ROBOTS: usize = 50;

pub fn run(file: &Path, show_derivatives: bool, json: bool) -> u8 {
    let compiled = match config::load(file) {
        Ok(loaded) => loaded.compiled,
        Err(e) => {
            let status = report_config_error(&e);
            if json {
                let errors = match &e {
                    config::ConfigError::Compile(d) => d.errors().len(),
                    _ => 1,
                };
                let doc = json!({ "file": file.display().to_string(), "valid": false, "errors": errors });
                if let Err(s) = write_text(None, &format!("{doc}\n")) {
                    return s.max(status);
                }
            }
            return status;
        }
    };
    print_warnings(&compiled);
    let text = if json {
        format!("{}\n", summary_json(file, &compiled))
    } else {
        summary(file, &compiled, show_derivatives)
    };
    match write_text(None, &text) {
        Ok(()) => exit::OK,
        Err(status) => status,
    }
}

/// `a` or `none`.
fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or("none".into(), |v| format!("{v} {unit}"))
}

fn summary(file: &Path, c: &Compiled, show_derivatives: bool) -> String {
    use std::fmt::Write as _;
    let scenario = c.scenario();
    let f = scenario.formation();
    let sy = &f.sync;
    let mut s = String::new();
    let _ = writeln!(s, "{}: formation \"{}\" is valid", file.display(), f.name);
    let _ = writeln!(s, "robots: {}", f.robots.len());
    // Large formations: the first robots only, unless derivatives were asked for.
    let shown = if show_derivatives { f.robots.len() } else { SUMMARY_ROBOTS };
    for (i, r) in f.robots.iter().enumerate().take(shown) {
        let _ = writeln!(
            s,
            "  {}: start (x, y, θ) = ({}, {}, {:.6}), s(0) = {}, k1 = {}, k2 = {}, γ = {}",
            r.name, r.start.x, r.start.y, r.start.theta, r.s_start, r.gains.k1, r.gains.k2, r.gains.gamma
        );
        // The path always; its derivatives on request.
        for order in 0..=if show_derivatives { 2 } else { 0 } {
            let (x, y) = c.derivatives_text(i, order);
            let _ = writeln!(s, "      ξ{} = ({x}, {y})", ["", "'", "''"][order]);
        }
        let _ = writeln!(
            s,
            "      desired speed at the start |ξ'(s(0))| ω₀(0) = {:.6} m/s",
            formation_dsl::lint::desired_start_speed(c, i)
        );
        let l = r.limits;
        if l.v_max.is_some() || l.omega_max.is_some() || l.tau_max.is_some() {
            let _ = writeln!(
                s,
                "      limits: v_max = {}, omega_max = {}, tau_max = {}",
                opt(l.v_max, "m/s"),
                opt(l.omega_max, "rad/s"),
                opt(l.tau_max, "N m")
            );
        }
    }
    if f.robots.len() > shown {
        let _ = writeln!(s, "  … and {} more", f.robots.len() - shown);
    }
    match scenario.dynamics() {
        None => {
            let _ = writeln!(s, "controller: kinematic (6)–(12)");
        }
        Some(d) => {
            let _ = writeln!(s, "controller: dynamic (29)–(35), per robot:");
            for (r, d) in f.robots.iter().zip(d).take(shown) {
                let w = &d.wheel;
                let _ = writeln!(
                    s,
                    "  {}: K1 = diag({}, {}), ν(0) = ({}, {})",
                    r.name,
                    d.k1[(0, 0)],
                    d.k1[(1, 1)],
                    d.nu0[0],
                    d.nu0[1]
                );
                let _ = writeln!(
                    s,
                    "      model (true plant): r = {}, b = {}, a = {}, m_c = {}, m_w = {}, I_c = {}, I_w = {}, I_m = {}, d11 = {}, d22 = {}",
                    w.r, w.b, w.a, w.m_c, w.m_w, w.i_c, w.i_w, w.i_m, w.d11, w.d22
                );
                let gain: Vec<String> = (0..6).map(|k| d.gain[(k, k)].to_string()).collect();
                let bounds: Vec<String> = d
                    .bounds
                    .iter()
                    .map(|b| format!("{} ± {} (layer {})", b.centre, b.radius, b.layer))
                    .collect();
                let initial: Vec<String> = d.initial_estimate.iter().map(f64::to_string).collect();
                let _ = writeln!(
                    s,
                    "      adapt: gain Γ = diag({}), Θ̂(0) = ({})",
                    gain.join(", "),
                    initial.join(", ")
                );
                let _ = writeln!(s, "      adapt: Θ within {}", bounds.join(", "));
            }
        }
    }
    let gl = &c.limits;
    let _ = writeln!(
        s,
        "limits: v_max = {}, omega_max = {}, tau_max = {}, safety_radius = {}",
        opt(gl.v_max, "m/s"),
        opt(gl.omega_max, "rad/s"),
        opt(gl.tau_max, "N m"),
        opt(f.safety_radius, "m")
    );
    let t_end = scenario.simulation().t_end;
    // inf ω₀ bracketed by branch and bound (never sampled).
    let inf = scenario.omega0_bounds().inf;
    let bound = inf.lower * (1.0 - sy.kappa1) * (1.0 - sy.kappa3);
    let (margin, margin_upper) = (sy.forward_margin(inf.lower), sy.forward_margin(inf.upper));
    let _ = writeln!(
        s,
        "sync: ε_ω = {}, κ1 = {}, κ2 = {}, κ3 = {}, weights (Γx, Γy, Γθ) = ({}, {}, {}), s₀(0) = {}",
        sy.eps_omega,
        sy.kappa1,
        sy.kappa2,
        sy.kappa3,
        sy.weights.gx,
        sy.weights.gy,
        sy.weights.gtheta,
        sy.s0_start
    );
    let factor = (1.0 - sy.kappa1) * (1.0 - sy.kappa3);
    let relation = if margin > 0.0 {
        format!("holds: ε_ω = {} < {bound:.6} ≤ inf ω₀ (1 − κ1)(1 − κ3)", sy.eps_omega)
    } else if margin_upper <= 0.0 {
        format!("is VIOLATED: ε_ω = {} ≥ {:.6} ≥ inf ω₀ (1 − κ1)(1 − κ3)", sy.eps_omega, inf.upper * factor)
    } else {
        format!(
            "is undecided: ε_ω = {} against inf ω₀ (1 − κ1)(1 − κ3) in [{bound:.6}, {:.6}]",
            sy.eps_omega,
            inf.upper * factor
        )
    };
    let _ = writeln!(
        s,
        "gain condition (21) {relation} (inf ω₀ in [{}, {}] on [0, {t_end}], by branch and bound), ε₂ ≥ {margin:.6}",
        inf.lower, inf.upper,
    );
    let st = scenario.simulation();
    let _ = writeln!(
        s,
        "simulate: t_end = {}, output_step = {}, rtol = {:e}, atol = {:e}, method = {}",
        st.t_end,
        st.output_step,
        st.rtol,
        st.atol,
        st.method.as_str()
    );
    match scenario.sampled() {
        None => {
            let _ = writeln!(s, "sampled-data control: off (continuous control)");
        }
        Some(sd) => {
            let noise = sd.noise.map_or("none".into(), |(xy, th)| format!("σ_xy = {xy} m, σ_θ = {th} rad"));
            let _ = writeln!(
                s,
                "sampled-data control: sample_period = {} s, delay = {} s, noise {noise}, seed = {}",
                sd.period, sd.delay, sd.seed
            );
        }
    }
    match scenario.safety() {
        None => {
            let _ = writeln!(s, "safety filter: off");
        }
        Some(sf) => {
            let _ = writeln!(
                s,
                "safety filter: radius r = {} m (R = r + 2λ = {} m between look-ahead points), lookahead λ = {} m, gain g = {} 1/s, omega_weight = {} m², {} obstacles{}",
                sf.radius,
                sf.outer_radius(),
                sf.lookahead,
                sf.gain,
                sf.omega_weight,
                sf.obstacles.len(),
                sf.sensing.map_or(String::new(), |d| format!(", sensing = {d} m"))
            );
        }
    }
    s
}

/// The summary as one JSON object (`check --json`).
fn summary_json(file: &Path, c: &Compiled) -> serde_json::Value {
    let scenario = c.scenario();
    let f = scenario.formation();
    let robots: Vec<serde_json::Value> = f
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            json!({
                "name": r.name,
                "start": [r.start.x, r.start.y, r.start.theta],
                "s_start": r.s_start,
                "gains": { "k1": r.gains.k1, "k2": r.gains.k2, "gamma": r.gains.gamma },
                "desired_start_speed": formation_dsl::lint::desired_start_speed(c, i),
                "limits": { "v_max": r.limits.v_max, "omega_max": r.limits.omega_max, "tau_max": r.limits.tau_max },
            })
        })
        .collect();
    let sy = &f.sync;
    let inf = scenario.omega0_bounds().inf;
    // `sampled` as the file writes it: `delay` and `seed` null when not given.
    let sd = scenario.sampled();
    let info = &c.source;
    json!({
        "file": file.display().to_string(),
        "valid": true,
        "errors": 0,
        "warnings": c.warnings.len(),
        "formation": f.name,
        "controller": if scenario.dynamics().is_some() { "dynamic" } else { "kinematic" },
        "robots": robots,
        "sync": {
            "eps_omega": sy.eps_omega, "kappa1": sy.kappa1, "kappa2": sy.kappa2, "kappa3": sy.kappa3,
            "s0_start": sy.s0_start, "inf_omega0": [inf.lower, inf.upper],
            "gain_condition_margin_lower": sy.forward_margin(inf.lower),
        },
        "limits": {
            "v_max": c.limits.v_max, "omega_max": c.limits.omega_max, "tau_max": c.limits.tau_max,
            "safety_radius": f.safety_radius,
        },
        "simulate": scenario.simulation(),
        "safety": scenario.safety(),
        "sampled": {
            "sample_period": sd.map(|s| s.period),
            "delay": sd.filter(|_| info.delay.is_some()).map(|s| s.delay),
            "noise": sd.and_then(|s| s.noise),
            "seed": sd.filter(|_| info.seed.is_some()).map(|s| s.seed),
        },
    })
}
