//! A seeded generator of `.formation` files from a grammar of the language: every
//! function and operator (incl. non-integer exponents), compositions, `fn`s, world and
//! body offsets (constant and s-dependent), inline paths, per-robot gains and start
//! parameters, time-varying ω₀ (incl. narrow dips between sample points), start boxes,
//! limits, safety radii and dynamic controllers. Besides smooth, well-posed files it
//! makes hard ones on purpose: kinks (`asin(sin u)`, `sqrt(u^2)`), the atan2 cut,
//! poles and domain edges near the end of the range, huge and tiny scales, ε_ω beyond
//! (21), starts outside their boxes.
//!
//! Files come as text with placeholders for the starts; [`finish`] fills them from the
//! compiled paths, so that most robots start near their paths.

use formation_core::random::Xoshiro256;

/// A generated file before its starts are known.
#[derive(Clone, Debug)]
pub struct Draft {
    /// The text with `@START{i}@`, `@BOX{i}@` placeholders.
    pub text: String,
    pub robots: usize,
    /// Per robot: (start perturbation xy, heading perturbation, box: None, Some(inside?)).
    pub starts: Vec<StartPlan>,
    /// Times where ω₀ may dip (for the oracle: extra probe points).
    pub t_hints: Vec<f64>,
    /// Parameters where a path may be singular or kinked.
    pub s_hints: Vec<f64>,
    /// Features, for the report of a falsified case.
    pub features: Vec<&'static str>,
}

#[derive(Clone, Copy, Debug)]
pub struct StartPlan {
    pub dxy: (f64, f64),
    pub dtheta: f64,
    /// Half-widths of a start box (x, y, θ), and whether the start lies inside it.
    pub start_box: Option<([f64; 3], bool)>,
}

/// A finished case.
#[derive(Clone, Debug)]
pub struct Case {
    pub name: String,
    pub text: String,
    pub t_hints: Vec<f64>,
    pub s_hints: Vec<f64>,
    pub features: Vec<&'static str>,
}

pub struct Rng(Xoshiro256);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(Xoshiro256::seed_from(seed))
    }
    pub fn u(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.0.uniform()
    }
    pub fn log_u(&mut self, a: f64, b: f64) -> f64 {
        (self.u(a.ln(), b.ln())).exp()
    }
    pub fn chance(&mut self, p: f64) -> bool {
        self.0.uniform() < p
    }
    pub fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[(self.0.next_u64() % xs.len() as u64) as usize]
    }
    pub fn int(&mut self, a: u64, b: u64) -> u64 {
        a + self.0.next_u64() % (b - a + 1)
    }
}

/// A number printed so that the language reads it back exactly enough.
fn n(x: f64) -> String {
    let s = format!("{x:.6}");
    if x < 0.0 {
        format!("({s})")
    } else {
        s
    }
}

/// A short readable number (3 significant digits), positive.
fn q(x: f64) -> String {
    let s = format!("{x:.3e}");
    // 1.234e-2 -> keep the language's float syntax.
    s.replace("e0", "").replace("e-0", "e-")
}

/// An affine argument `w*s + p` of small slope.
fn arg(r: &mut Rng, var: &str) -> String {
    let w = r.log_u(0.03, 0.8);
    let p = r.u(-2.0, 2.0);
    format!("({}*{var} + {})", q(w), n(p))
}

/// One bounded, smooth term of amplitude about `amp` in `var`, from every function of
/// the language; `hard` allows kinks, cuts, poles and domain edges.
fn term(
    r: &mut Rng,
    var: &str,
    amp: f64,
    hard: bool,
    features: &mut Vec<&'static str>,
    fns: &[String],
) -> String {
    let u = arg(r, var);
    let a = q(amp);
    if hard && r.chance(0.5) {
        let options = [
            ("asin-kink", format!("{a}*asin(sin({u}))")),
            ("acos-kink", format!("{a}*acos(cos({u}))")),
            ("sqrt-kink", format!("{a}*sqrt(({u})^2)")),
            ("pow-kink", format!("{a}*(({u})^2)^0.5")),
            ("atan2-cut", format!("{a}*atan2(sin({u}), cos({u}))")),
            ("atan2-cut-scaled", format!("{a}*({u})*atan2(sin({u}), cos({u}))")),
            ("tan-pole", format!("{a}*tan({u})")),
            ("near-kink", format!("{a}*sqrt(({u})^2 + 1e-10)")),
            ("huge-exp", format!("{a}*exp(20*sin({u}))")),
            ("tiny-scale", format!("1e-7*{a}*sin(1e3*{u})")),
            ("sqrt-edge", format!("{a}*sqrt(1 - 0.999999*sin({u})^2)")),
            ("ln-edge", format!("{a}*ln(1.000001 + sin({u}))")),
            ("pow-frac", format!("{a}*(1.0001 + sin({u}))^0.3")),
            ("asin-edge", format!("{a}*asin(0.9999999*sin({u}))")),
        ];
        let k = (r.0.next_u64() % options.len() as u64) as usize;
        let (f, t) = options[k].clone();
        features.push(f);
        return t;
    }
    let choices: [&dyn Fn(&mut Rng) -> String; 19] = [
        &|_| format!("{a}*sin({u})"),
        &|_| format!("{a}*cos({u})"),
        &|_| format!("{a}*tanh({u})"),
        &|_| format!("{a}*atan({u})"),
        &|_| format!("{a}*exp(-({u})^2)"),
        &|_| format!("{a}*sinh(0.3*sin({u}))"),
        &|_| format!("{a}*(cosh(0.5*sin({u})) - 1)"),
        &|_| format!("{a}*sqrt(1 + sin({u})^2)"),
        &|_| format!("{a}*ln(2 + cos({u}))"),
        &|_| format!("{a}*asin(0.5*sin({u}))"),
        &|_| format!("{a}*acos(0.3*cos({u}))"),
        &|r| format!("{a}*(2 + cos({u}))^{}", q(r.u(0.2, 2.5))),
        &|_| format!("{a}*tan(0.4*sin({u}))"),
        &|_| format!("{a}*atan2(sin({u}), 2 + cos({u}))"),
        &|_| format!("{a}*({u})^2/(1 + ({u})^2)"),
        &|_| format!("{a}*sin({u})*cos(0.5*{u})"),
        &|_| format!("{a}*cos({u})^3"),
        &|_| format!("{a}/(1.5 + sin({u}))"),
        &|_| format!("{a}*exp(0.5*sin({u}))"),
    ];
    if !fns.is_empty() && r.chance(0.2) {
        let f = r.pick(fns).clone();
        return format!("{a}*{f}({u})");
    }
    let k = (r.0.next_u64() % choices.len() as u64) as usize;
    choices[k](r)
}

/// A sum/product of 1–3 terms.
fn expr(
    r: &mut Rng,
    var: &str,
    amp: f64,
    hard: bool,
    features: &mut Vec<&'static str>,
    fns: &[String],
) -> String {
    let k = r.int(1, 3);
    let mut out = term(r, var, amp, hard, features, fns);
    for _ in 1..k {
        let h = hard && r.chance(0.3);
        let t = term(r, var, amp * 0.5, h, features, fns);
        out = match r.int(0, 3) {
            0 => format!("{out} + {t}"),
            1 => format!("{out} - {t}"),
            2 => format!("{out} + ({t})*({})", term(r, var, 0.5, false, features, fns)),
            _ => format!("{out} - ({t})/(2 + {})", term(r, var, 0.5, false, features, fns)),
        };
    }
    out
}

/// ω₀(t): constant, oscillating, ramped, decaying, or with a narrow dip (maybe below 0)
/// placed between the resolver's sample points. Returns the text, an estimate of its
/// infimum over [0, t_end] and probe times.
fn omega0(r: &mut Rng, t_end: f64, features: &mut Vec<&'static str>, hints: &mut Vec<f64>) -> (String, f64) {
    let c = r.log_u(0.3, 6.0);
    match r.int(0, 6) {
        0 | 1 => (q(c), c),
        2 => {
            let top = if r.chance(0.15) { 1.3 } else { 0.8 };
            let a = c * r.u(0.1, top);
            let w = r.log_u(0.1, 5.0);
            if a > c {
                features.push("omega0-negative");
            }
            (format!("{} + {}*sin({}*t)", q(c), q(a), q(w)), c - a)
        }
        3 => {
            // A narrow dip halfway between two of 10,001 sample points of [0, t_end].
            let step = t_end / 10_000.0;
            let t0 = step * (r.int(1000, 9000) as f64 + 0.5);
            let depth = c * if r.chance(0.5) { r.u(1.2, 20.0) } else { r.u(0.1, 0.9) };
            let width = 1.0 / (step * 0.1).powi(2);
            hints.push(t0);
            features.push(if depth > c { "omega0-dip-negative" } else { "omega0-dip" });
            (format!("{} - {}*exp(-{}*(t - {})^2)", q(c), q(depth), q(width), n(t0)), c - depth)
        }
        4 => {
            let t0 = r.u(0.0, t_end);
            (format!("{}*(1 + 0.5*tanh(t - {}))", q(c), n(t0)), c * 0.5)
        }
        5 => {
            let k = r.u(0.01, 0.3);
            (format!("{}/(1 + {}*t)", q(c), q(k)), c / (1.0 + k * t_end))
        }
        _ => {
            let w = r.log_u(0.1, 3.0);
            (format!("{}*(1.5 + cos({}*t))/2.5", q(c), q(w)), c * 0.2)
        }
    }
}

/// Draws the file of case `index` of run `seed`.
pub fn draft(seed: u64, index: u64) -> Draft {
    let mut r = Rng::new(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut features = Vec::new();
    let mut t_hints = Vec::new();
    let mut s_hints = Vec::new();
    let dynamic = r.chance(0.15);
    let hard = r.chance(0.45);
    let t_end = if r.chance(0.15) { r.u(6.0, 20.0) } else { r.u(1.0, 6.0) };
    let mut text = format!("// generated: seed {seed}, case {index}\nformation \"gen-{index}\"\n\n");
    let mut fns = Vec::new();
    if r.chance(0.3) {
        text += "const amp = 0.7\n";
    }
    if r.chance(0.3) {
        let body = term(&mut r, "x", 1.0, false, &mut features, &[]);
        text += &format!("fn bump(x) = {body}\n");
        fns.push("bump".to_string());
        features.push("fn");
    }
    if r.chance(0.15) {
        text += "fn mix(x, y) = x*cos(y) + 0.5*sin(x)*y\n";
        features.push("fn2");
    }
    // The centre path.
    let speed = if dynamic { r.u(0.05, 0.15) } else { r.log_u(0.05, 2.0) };
    let s_start = r.u(-3.0, 3.0);
    let centre = match r.int(0, 9) {
        0 => {
            features.push("circle");
            let rad = r.log_u(0.5, 5.0);
            let w = speed / rad;
            format!("({}*cos({}*s), {}*sin({}*s))", q(rad), q(w), q(rad), q(w))
        }
        1 if hard => {
            features.push("atan2-cut-path");
            s_hints.push(std::f64::consts::PI);
            "((s - pi)*atan2(sin(s), cos(s)) + pi*s, (s - pi)^2)".to_string()
        }
        2 if hard => {
            // Near-singular: |ξ'|² = (3s² + d)² + 4s²·c² ≥ d² at s = 0 (tiny).
            features.push("near-singular");
            let d = r.log_u(1e-6, 1e-2);
            s_hints.push(0.0);
            format!("(s^3 + {}*s, {}*s^2)", q(d), q(r.log_u(1e-3, 1.0)))
        }
        3 if hard => {
            features.push("pole-at-edge");
            // tan(w s) has its first pole at π/(2w): put it just past the run's reach.
            let w = r.log_u(0.02, 0.3);
            s_hints.push(std::f64::consts::FRAC_PI_2 / w);
            format!("(s, tan({}*s))", q(w))
        }
        4 => {
            features.push("mix");
            let e = expr(&mut r, "s", 0.5, hard, &mut features, &fns);
            let wig = if text.contains("fn mix") { "mix(0.1*s, 0.2)" } else { "sin(0.1*s)" };
            format!("({}*s + 0.3*{wig}, {e})", q(speed))
        }
        _ => {
            let amp = if r.chance(0.1) { r.log_u(1e-6, 1e3) } else { r.log_u(0.05, 2.0) } * speed;
            let e = expr(&mut r, "s", amp, hard, &mut features, &fns);
            let wig = if r.chance(0.3) {
                format!(" + {}", term(&mut r, "s", speed * 0.3, hard, &mut features, &fns))
            } else {
                String::new()
            };
            format!("({}*s{wig}, {e})", q(speed))
        }
    };
    text += &format!("path center(s) = {centre}\n\n");
    // Robots.
    let mut robots = r.int(1, 3) as usize;
    let mut starts = Vec::new();
    let lane = r.u(0.3, 1.5);
    for i in 0..robots {
        let path = match r.int(0, 5) {
            0 => "center".to_string(),
            1 | 2 => format!("center + world(0, {})", n(lane * (i as f64 - 1.0))),
            3 => {
                features.push("body-offset");
                format!("center + body({}, {})", n(r.u(-0.5, 0.5)), n(lane * (i as f64 - 1.0)))
            }
            4 => {
                features.push("s-offset");
                let h = hard && r.chance(0.3);
                let e = term(&mut r, "s", 0.3 * lane, h, &mut features, &fns);
                if r.chance(0.5) {
                    format!("center + world(0, {} + {e})", n(lane * (i as f64 - 1.0)))
                } else {
                    format!("center + body(0, {} + {e})", n(lane * (i as f64 - 1.0)))
                }
            }
            _ => {
                features.push("inline");
                let h = hard && r.chance(0.5);
                let e = expr(&mut r, "s", 0.3, h, &mut features, &fns);
                format!("({}*s + {}, {e} + {})", q(speed), n(r.u(-1.0, 1.0)), n(lane * i as f64))
            }
        };
        let far = r.chance(0.15);
        let spread = if far { r.u(0.5, 3.0) } else { r.u(0.0, 0.3) };
        let plan = StartPlan {
            dxy: (r.u(-spread, spread), r.u(-spread, spread)),
            dtheta: r.u(-0.5, 0.5) * if far { 4.0 } else { 1.0 },
            start_box: if r.chance(0.4) {
                let inside = !r.chance(0.2);
                if !inside {
                    features.push("start-outside-box");
                }
                Some(([r.u(0.01, 0.3), r.u(0.01, 0.3), r.u(0.01, 0.3)], inside))
            } else {
                None
            },
        };
        starts.push(plan);
        let mut body = format!("path = {path}; start = @START{i}@");
        if plan.start_box.is_some() {
            body += &format!("; start_box = @BOX{i}@");
        }
        if r.chance(0.2) {
            features.push("robot-s");
            body += &format!("; s = {}", n(s_start + r.u(-0.5, 0.5)));
        }
        if r.chance(0.2) {
            features.push("robot-gains");
            body += &format!("; k1 = {}; k2 = {}", q(r.log_u(0.1, 20.0)), q(r.log_u(0.1, 20.0)));
        }
        if dynamic {
            body += &format!("; nu0 = ({}, 0)", n(speed * r.u(0.5, 2.0)));
        }
        text += &format!("robot r{} {{ {body} }}\n", i + 1);
    }
    text += "\n";
    // Controller.
    let (k1, k2, gamma) = (r.log_u(0.1, 30.0), r.log_u(0.1, 30.0), r.log_u(0.2, 5.0));
    if dynamic {
        text += &format!(
            "controller dynamic {{\n  k1 = {}; k2 = {}; gamma = {}\n  K1 = diag({}, {})\n  model = etsro\n  adapt {{\n    gain = diag({}, {}, {}, {}, {}, {})\n    true_within = relative({})\n    layer = (0.0005, 0.1, 0.001, 0.6, 0.01, 0.006)\n    initial = nominal\n  }}\n}}\n\n",
            q(k1.min(3.0)), q(k2.min(3.0)), q(gamma), q(r.log_u(0.5, 10.0)), q(r.log_u(0.5, 10.0)),
            q(r.log_u(0.1, 2.0)), q(r.log_u(100.0, 2000.0)), q(r.log_u(0.5, 5.0)), q(r.log_u(1000.0, 8000.0)),
            q(r.log_u(1.0, 10.0)), q(r.log_u(1.0, 10.0)), q(r.u(0.02, 0.2)),
        );
        features.push("dynamic");
    } else {
        text +=
            &format!("controller kinematic {{ k1 = {}; k2 = {}; gamma = {} }}\n\n", q(k1), q(k2), q(gamma));
    }
    // Synchronisation.
    let (w0, inf_est) = omega0(&mut r, t_end, &mut features, &mut t_hints);
    let kappa1 = if r.chance(0.3) { 0.0 } else { r.u(0.0, 0.9) };
    let kappa3 = if r.chance(0.3) { 0.0 } else { r.u(0.0, 0.9) };
    let kappa2 = r.u(0.0, 3.0);
    let limit = inf_est * (1.0 - kappa1) * (1.0 - kappa3);
    let eps = if limit <= 0.0 {
        r.log_u(0.01, 1.0)
    } else if r.chance(0.12) {
        features.push("eps-too-large");
        limit * r.u(1.02, 2.0)
    } else {
        limit * r.u(0.05, 0.95)
    };
    let weights = if r.chance(0.3) {
        format!("diag({}, {}, {})", q(r.u(0.1, 2.0)), q(r.u(0.1, 2.0)), q(r.u(0.1, 2.0)))
    } else {
        "identity".to_string()
    };
    text += &format!(
        "sync {{\n  eps_omega = {}\n  omega0(t) = {w0}\n  kappa1 = {}; kappa2 = {}; kappa3 = {}\n  weights = {weights}\n  s_start = {}\n}}\n\n",
        q(eps), n(kappa1), n(kappa2), n(kappa3), n(s_start)
    );
    // Limits: so that cert.gains runs (and sometimes the safety radius).
    let mut limits = Vec::new();
    if r.chance(0.45) {
        features.push("limits");
        // Generous limits half of the time, so that certificate G is often proved.
        let wide = if r.chance(0.5) { 30.0 } else { 1.0 };
        limits.push(format!("v_max = {}", q(wide * r.log_u(0.3, 30.0))));
        limits.push(format!("omega_max = {}", q(wide * r.log_u(0.5, 60.0))));
        if dynamic {
            limits.push(format!("tau_max = {}", q(wide * r.log_u(0.3, 5.0))));
        }
    }
    if robots > 1 && r.chance(0.3) {
        features.push("safety-radius");
        limits.push(format!("safety_radius = {}", q(r.log_u(0.02, lane))));
    }
    if !limits.is_empty() {
        text += &format!("limits {{ {} }}\n\n", limits.join("; "));
    }
    // Sampled-data control (kinematic files only: certificate S of a dynamic loop takes
    // tens of seconds): cert.sampled runs and its oracle attacks what it proves.
    let sampled = if !dynamic && r.chance(0.2) {
        features.push("sampled");
        let period = r.log_u(0.01, 0.2);
        let delay = if r.chance(0.4) { 0.0 } else { period * r.u(0.0, 1.5) };
        format!("; sample_period = {}; delay = {}", q(period), q(delay))
    } else {
        String::new()
    };
    // The safety filter (kinematic files): random radii against the lanes, random
    // obstacle fields near the paths, tight or loose gains and look-aheads; sampled
    // files need limits, so without them the language refuses the file (counted).
    if !dynamic && robots >= 1 && r.chance(0.4) {
        features.push("safety");
        // Mostly below the lane spacing (so the starts near the paths lie in the safe
        // set); sometimes above it, so the desired formation itself is unsafe.
        let radius = if r.chance(0.8) { r.log_u(0.03, 0.6 * lane) } else { r.log_u(0.6 * lane, 1.5 * lane) };
        let mut keys = vec![format!("radius = {}", q(radius))];
        if r.chance(0.3) {
            keys.push(format!("lookahead = {}", q(radius * r.u(0.05, 1.0))));
        }
        if r.chance(0.4) {
            keys.push(format!("gain = {}", q(r.log_u(0.1, 100.0))));
        }
        if r.chance(0.2) {
            keys.push(format!("omega_weight = {}", q(r.log_u(0.01, 2.0))));
        }
        if r.chance(0.15) {
            features.push("safety-sensing");
            keys.push(format!("sensing = {}", q(r.log_u(0.1, 5.0))));
        }
        let mut obstacles = Vec::new();
        for _ in 0..r.int(0, 3) {
            // Near the centre path's start region, where the robots begin.
            let (cx, cy) = (r.u(-3.0, 6.0), r.u(-3.0, 3.0));
            if r.chance(0.6) {
                obstacles.push(format!("circle({}, {}, {})", n(cx), n(cy), q(r.log_u(0.05, 1.0))));
            } else {
                // A wall `dist` behind (cx, cy), its normal pointing at that point.
                let (a, dist) = (r.u(0.0, std::f64::consts::TAU), r.u(0.5, 5.0));
                let (nx, ny) = (a.cos(), a.sin());
                let (qx, qy) = (cx - dist * nx, cy - dist * ny);
                obstacles.push(format!("wall(({}, {}), ({}, {}))", n(qx), n(qy), n(nx), n(ny)));
            }
        }
        if !obstacles.is_empty() {
            features.push("safety-obstacles");
            keys.push(format!("obstacles = ({})", obstacles.join(", ")));
        }
        text += &format!("safety {{ {} }}\n\n", keys.join("; "));
        // A robot driving head-on against the formation, along a straight line that
        // crosses the centre path near the start: crossing paths and head-on pairs.
        if r.chance(0.35) {
            features.push("safety-head-on");
            let (x0, y0) = (speed * s_start + r.u(1.0, 4.0), lane * r.u(-1.0, 1.0));
            let plan =
                StartPlan { dxy: (r.u(-0.1, 0.1), r.u(-0.1, 0.1)), dtheta: r.u(-0.2, 0.2), start_box: None };
            let line = format!(
                "robot r{} {{ path = ({} - {}*s, {}); start = @START{}@ }}\n",
                robots + 1,
                n(x0),
                q(speed),
                n(y0),
                robots
            );
            text = text.replacen("\ncontroller ", &format!("{line}\ncontroller "), 1);
            starts.push(plan);
            robots += 1;
        }
    }
    text += &format!("simulate {{ t_end = {}; output_step = {}{sampled} }}\n", q(t_end), q(t_end / 100.0));
    text += &format!("verify {{ samples = 100; seed = {index} }}\n");
    features.sort_unstable();
    features.dedup();
    Draft { text, robots, starts, t_hints, s_hints, features }
}

/// The draft with placeholder starts, compilable: every robot at the origin.
pub fn placeholder(d: &Draft) -> String {
    let mut t = d.text.clone();
    for i in 0..d.robots {
        t = t.replace(&format!("@START{i}@"), "(0, 0, 0)");
        t = t.replace(&format!("@BOX{i}@"), "((-1, 1), (-1, 1), (-1, 1))");
    }
    t
}

/// Fills the starts: robot i at `ξᵢ(sᵢ(0))` plus its planned perturbation, heading
/// `θ_d` plus its perturbation; its box around the start (or beside it).
pub fn finish(d: &Draft, name: String, desired: &[(f64, f64, f64)]) -> Case {
    let mut t = d.text.clone();
    for (i, (plan, &(x, y, th))) in d.starts.iter().zip(desired).enumerate() {
        let (sx, sy, sth) = (x + plan.dxy.0, y + plan.dxy.1, th + plan.dtheta);
        t = t.replace(&format!("@START{i}@"), &format!("({}, {}, {})", n(sx), n(sy), n(sth)));
        if let Some((w, inside)) = plan.start_box {
            let c = if inside { [sx, sy, sth] } else { [sx + 3.0 * w[0] + 0.2, sy, sth] };
            let b = format!(
                "(({}, {}), ({}, {}), ({}, {}))",
                n(c[0] - w[0]),
                n(c[0] + w[0]),
                n(c[1] - w[1]),
                n(c[1] + w[1]),
                n(c[2] - w[2]),
                n(c[2] + w[2])
            );
            t = t.replace(&format!("@BOX{i}@"), &b);
        }
    }
    Case {
        name,
        text: t,
        t_hints: d.t_hints.clone(),
        s_hints: d.s_hints.clone(),
        features: d.features.clone(),
    }
}
