//! Figures like the paper's Fig. 4 (plotters draws SVG; the PNG is that SVG
//! rasterised by resvg; no system libraries):
//! (a) desired paths and actual trajectories, with the formation drawn at five
//! instants (robots as oriented triangles joined in the order of `plot { shape }`),
//! (b)–(d) x_e, y_e, θ_e per robot against time, (e) the path-parameter error
//! `sqrt(Σ(sᵢ − s₀)²)`, (f) forward velocities; for dynamic files also (g) wheel
//! torques and (h) parameter estimates. One colour per robot, the same in every panel.

use std::path::{Path, PathBuf};

use formation_core::safety::{Obstacle, SafetySpec};
use formation_core::simulate::Sample;
use formation_core::Formation;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

/// The font every figure uses, committed so that PNG text needs no system fonts.
pub(crate) const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// One colour per robot (cycled past ten robots).
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
];

/// The colour of robot `i`.
pub fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

/// Registers the committed font as plotters' `sans-serif` (once per process).
pub fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| "the committed font could not be loaded".to_string())
    })
    .clone()
}

/// Image formats written by `formation plot`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// Scalable vector graphics.
    Svg,
    /// Portable network graphics.
    Png,
}

impl ImageFormat {
    fn extension(self) -> &'static str {
        match self {
            ImageFormat::Svg => "svg",
            ImageFormat::Png => "png",
        }
    }
}

/// What a figure shows: the run and the names to label it with.
pub struct Run<'a> {
    /// The formation (for the desired paths).
    pub formation: &'a Formation,
    /// The samples of the run.
    pub samples: &'a [Sample],
    /// True parameters Θ per robot (dynamic files), for the estimates panel.
    pub true_theta: Option<Vec<[f64; 6]>>,
    /// `plot { shape }`: the order in which the snapshots join the robots
    /// (`None`: file order, open).
    pub shape: Option<Vec<usize>>,
    /// Sizes of the figures and their text.
    pub style: Style,
    /// The safety filter the run went through, if any: panel (a) draws its obstacles,
    /// and the time panels shade where it acted.
    pub safety: Option<SafetySpec>,
}

/// Sizes of the figures and their text, in pixels at 96 dpi.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Style {
    /// The size of each single panel; the overview is twice as wide and high.
    pub size: (u32, u32),
    /// Text of legends (ticks are 2 px smaller, captions 4 px larger, titles 10 px).
    pub font_size: f64,
    /// PNG pixels per inch (the SVG is at 96; the PNG is scaled by dpi / 96).
    pub dpi: f64,
}

impl Default for Style {
    fn default() -> Self {
        Style { size: (900, 450), font_size: 14.0, dpi: 96.0 }
    }
}

impl Style {
    /// `px` at the default font size, scaled to this one (room for text).
    fn scaled(&self, px: u32) -> u32 {
        (px as f64 * self.font_size / 14.0).round() as u32
    }

    /// The font of text `extra` px larger than the base size.
    fn font(&self, extra: f64) -> FontDesc<'static> {
        ("sans-serif", self.font_size + extra).into_font()
    }
}

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// The figures written by `formation plot`: file stem and size, from the size of a
/// single panel.
fn figures(dynamic: bool, (w, h): (u32, u32)) -> Vec<(&'static str, (u32, u32))> {
    let mut f = vec![
        ("overview", (2 * w, 2 * h)),
        ("a-paths", (w, (4 * h / 3).min(w))),
        ("b-xe", (w, h)),
        ("c-ye", (w, h)),
        ("d-thetae", (w, h)),
        ("e-path-parameter-error", (w, h)),
        ("f-velocity", (w, h)),
    ];
    if dynamic {
        f.push(("g-torques", (w, h)));
        f.push(("h-estimates", (3 * w / 2, 3 * h / 2)));
    }
    f
}

/// Width of the legend column at the right of every figure, off the data.
const LEGEND_WIDTH: u32 = 200;

/// How a legend entry's sample is drawn.
enum Key {
    /// A solid line of a colour and width.
    Line(RGBColor, u32),
    /// A dashed line.
    Dashed(RGBColor),
    /// A robot's oriented triangle.
    Triangle(RGBColor),
    /// A heading only, no sample.
    Heading,
}

/// Draws `entries` top to bottom in `area` (the figure's legend column).
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    style: &Style,
    entries: &[(Key, String)],
) -> PlotResult {
    let font = style.font(0.0);
    let row = (1.6 * style.font_size).round() as i32;
    let mut y = 40;
    for (key, label) in entries {
        let mid = y + row / 2 - 3;
        match key {
            Key::Line(c, w) => area.draw(&PathElement::new(vec![(8, mid), (36, mid)], c.stroke_width(*w))),
            Key::Dashed(c) => {
                area.draw(&DashedPathElement::new(vec![(8, mid), (36, mid)], 5, 3, c.stroke_width(2)))
            }
            Key::Triangle(c) => {
                let at = |p: &(i32, i32)| (p.0 + 22, p.1 + mid);
                let tri = triangle((1.0, 0.0));
                area.draw(&Polygon::new(tri.iter().map(at).collect::<Vec<_>>(), c.filled())).and_then(|()| {
                    area.draw(&PathElement::new(closed(&tri).iter().map(at).collect::<Vec<_>>(), BLACK))
                })
            }
            Key::Heading => Ok(()),
        }
        .map_err(err)?;
        let x = if matches!(key, Key::Heading) { 8 } else { 44 };
        area.draw(&Text::new(label.clone(), (x, y), font.clone())).map_err(err)?;
        y += row;
    }
    Ok(())
}

/// One entry per robot: its colour and name.
fn robot_keys(run: &Run<'_>) -> Vec<(Key, String)> {
    robot_names(run).into_iter().enumerate().map(|(i, n)| (Key::Line(colour(i), 3), n)).collect()
}

/// The corners of a robot's triangle round its position, in pixels, pointing along
/// `dir` (pixel space, y down): long enough to read the heading, small enough
/// not to hide the formation.
fn triangle(dir: (f64, f64)) -> Vec<(i32, i32)> {
    let norm = dir.0.hypot(dir.1);
    let (ux, uy) = if norm > 0.0 && norm.is_finite() { (dir.0 / norm, dir.1 / norm) } else { (1.0, 0.0) };
    let at = |ahead: f64, left: f64| {
        ((ahead * ux + left * uy).round() as i32, (ahead * uy - left * ux).round() as i32)
    };
    vec![at(9.0, 0.0), at(-5.0, 5.0), at(-5.0, -5.0)]
}

/// A plane chart in metres.
pub(crate) type PlaneChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The robots as oriented triangles in their colours; `scale` is pixels per metre
/// on each axis, so a heading points along the drawn trajectory even when the
/// axes are not to scale.
pub(crate) fn draw_robots<DB: DrawingBackend>(
    chart: &mut PlaneChart<'_, DB>,
    robots: &[formation_core::simulate::RobotSample],
    (kx, ky): (f64, f64),
) -> PlotResult {
    for (i, r) in robots.iter().enumerate() {
        let tri = triangle((kx * r.theta.cos(), -ky * r.theta.sin()));
        let outline = closed(&tri);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((r.x, r.y))
                    + Polygon::new(tri, colour(i).filled())
                    + PathElement::new(outline, BLACK.stroke_width(1)),
            ))
            .map_err(err)?;
    }
    Ok(())
}

/// `points` with the first repeated at the end (a polygon's outline).
fn closed(points: &[(i32, i32)]) -> Vec<(i32, i32)> {
    points.iter().chain(points.first()).copied().collect()
}

/// Splits a figure into the drawing and the legend column at its right.
fn with_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    style: &Style,
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let w = area.dim_in_pixel().0;
    area.split_horizontally(w.saturating_sub(style.scaled(LEGEND_WIDTH)))
}

/// Draws figure `stem` onto `root`; returns the marks that tie its snapshot lines
/// to the robots' positions (see [`annotate`]).
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    stem: &str,
    run: &Run<'_>,
    instants: &[usize],
) -> Result<Vec<Mark>, String> {
    root.fill(&WHITE).map_err(err)?;
    let single = |keys: Vec<(Key, String)>| -> Result<DrawingArea<DB, Shift>, String> {
        let (plot, side) = with_legend(root, &run.style);
        let mut all = robot_keys(run);
        all.extend(keys);
        legend(&side, &run.style, &all)?;
        Ok(plot)
    };
    let v_limit = limit(run, |l| l.v_max);
    let limit_key =
        |limit: Option<f64>, unit: &str| limit.map(|l| (Key::Line(BLACK, 1), format!("limit ±{l} {unit}")));
    let mut marks = Vec::new();
    match stem {
        "overview" => {
            let title = format!("formation \"{}\"", run.formation.name);
            let mut keys = paths_keys(run, instants);
            keys.extend(limit_key(v_limit, "m/s"));
            let root = single(keys)?.titled(&title, run.style.font(10.0)).map_err(err)?;
            let areas = root.split_evenly((2, 3));
            marks = paths_panel(&areas[0], run, instants)?;
            error_panel(&areas[1], run, "(b) x_e", "x_e (m)", None, |s, i| s.robots[i].xe)?;
            error_panel(&areas[2], run, "(c) y_e", "y_e (m)", None, |s, i| s.robots[i].ye)?;
            error_panel(&areas[3], run, "(d) θ_e", "θ_e (rad)", None, |s, i| s.robots[i].thetae)?;
            sync_panel(&areas[4], run)?;
            error_panel(&areas[5], run, "(f) forward velocity", "v (m/s)", v_limit, |s, i| s.robots[i].v)?;
        }
        "a-paths" => marks = paths_panel(&single(paths_keys(run, instants))?, run, instants)?,
        "b-xe" => {
            error_panel(&single(vec![])?, run, "(b) along-track error x_e", "x_e (m)", None, |s, i| {
                s.robots[i].xe
            })?
        }
        "c-ye" => error_panel(&single(vec![])?, run, "(c) lateral error y_e", "y_e (m)", None, |s, i| {
            s.robots[i].ye
        })?,
        "d-thetae" => {
            error_panel(&single(vec![])?, run, "(d) heading error θ_e", "θ_e (rad)", None, |s, i| {
                s.robots[i].thetae
            })?
        }
        "e-path-parameter-error" => sync_panel(&single(vec![])?, run)?,
        "f-velocity" => {
            let area = single(limit_key(v_limit, "m/s").into_iter().collect())?;
            error_panel(&area, run, "(f) forward velocity v", "v (m/s)", v_limit, |s, i| s.robots[i].v)?
        }
        "g-torques" => {
            let mut keys = vec![
                (Key::Line(BLACK, 2), "right wheel τ_R".to_string()),
                (Key::Dashed(BLACK), "left wheel τ_L".to_string()),
            ];
            let tau_limit = limit(run, |l| l.tau_max);
            keys.extend(limit_key(tau_limit, "N m"));
            torque_panel(&single(keys)?, run, tau_limit)?
        }
        "h-estimates" => {
            estimates_panel(&single(vec![(Key::Line(BLACK, 1), "true value".to_string())])?, run)?
        }
        other => return Err(format!("unknown figure {other}")),
    }
    Ok(marks)
}

/// The largest of the robots' limits read by `get`, if any robot has one.
fn limit(run: &Run<'_>, get: impl Fn(&formation_core::ActuatorLimits) -> Option<f64>) -> Option<f64> {
    run.formation.robots.iter().filter_map(|r| get(&r.limits)).reduce(f64::max)
}

/// The legend entries of panel (a).
fn paths_keys(run: &Run<'_>, instants: &[usize]) -> Vec<(Key, String)> {
    let grey = RGBColor(90, 90, 90);
    let mut keys = vec![
        (Key::Line(grey, 1), "desired path (thin)".to_string()),
        (Key::Line(grey, 3), "trajectory (thick)".to_string()),
        (Key::Triangle(grey), "robot and heading".to_string()),
        (Key::Heading, "formation at".to_string()),
    ];
    for (k, &idx) in instants.iter().enumerate() {
        keys.push((Key::Line(shade(k, instants.len()), 1), format!("t = {} s", seconds(run.samples[idx].t))));
    }
    if instants.iter().any(|&idx| off_paths(run, idx)) {
        keys.push((Key::Dashed(RGBColor(120, 120, 120)), "desired formation".to_string()));
    }
    keys
}

/// A time for a legend: at most three decimals, no trailing zeros.
fn seconds(t: f64) -> String {
    let s = format!("{t:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// The grey of snapshot `k` of `n`: light early, black last, so the order of the
/// snapshots reads without colour.
fn shade(k: usize, n: usize) -> RGBColor {
    let l = (170 * (n.saturating_sub(1) - k.min(n.saturating_sub(1))) / n.saturating_sub(1).max(1)) as u8;
    RGBColor(l, l, l)
}

/// The desired positions at equal path parameter: each robot's path at s₀.
fn desired_formation(run: &Run<'_>, idx: usize) -> Vec<(f64, f64)> {
    let s0 = run.samples[idx].s0;
    run.formation
        .robots
        .iter()
        .map(|r| {
            let p = r.path.derivatives(s0, 0)[0];
            (p.x, p.y)
        })
        .collect()
}

/// Whether the robots are visibly off their desired formation at sample `idx`:
/// some robot is further from its desired position than 2 % of the formation's size.
fn off_paths(run: &Run<'_>, idx: usize) -> bool {
    let desired = desired_formation(run, idx);
    let size = padded(desired.iter().map(|p| p.0)).1 - padded(desired.iter().map(|p| p.0)).0
        + padded(desired.iter().map(|p| p.1)).1
        - padded(desired.iter().map(|p| p.1)).0;
    run.samples[idx].robots.iter().zip(&desired).any(|(r, d)| (r.x - d.0).hypot(r.y - d.1) > 0.02 * size)
}

/// The robot indices in the order the snapshots join them.
pub(crate) fn shape_order(run: &Run<'_>) -> Vec<usize> {
    run.shape.clone().unwrap_or_else(|| (0..run.formation.robots.len()).collect())
}

fn robot_names(run: &Run<'_>) -> Vec<String> {
    run.formation.robots.iter().map(|r| r.name.clone()).collect()
}

/// The range of `values` with a small margin (and a non-empty span).
fn padded(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(1e-9 * (1.0 + lo.abs()));
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// The y range of a time series: the full range, unless a short transient makes it
/// more than 5× the range of the central 98 % of values — then that central range,
/// and `true` so the caption can say it is clipped.
fn robust_range(values: &[f64]) -> ((f64, f64), bool) {
    let full = padded(values.iter().copied());
    let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if sorted.len() < 50 {
        return (full, false);
    }
    sorted.sort_by(f64::total_cmp);
    let q = |p: f64| sorted[((sorted.len() - 1) as f64 * p) as usize];
    let central = padded([q(0.01), q(0.99)].into_iter());
    if (full.1 - full.0) > 5.0 * (central.1 - central.0) {
        (central, true)
    } else {
        (full, false)
    }
}

/// `range` widened to show the limit lines ±`limit` on the sides the data reaches,
/// when they are within twice the data's span (further ones would squash the data).
fn with_limit(range: (f64, f64), limit: Option<f64>) -> ((f64, f64), Vec<f64>) {
    let Some(l) = limit.filter(|l| l.is_finite() && *l > 0.0) else { return (range, vec![]) };
    let span = range.1 - range.0;
    let lines: Vec<f64> = [l, -l]
        .into_iter()
        .filter(|&v| {
            if v > 0.0 {
                range.1 > 0.0 && v <= range.1 + 2.0 * span
            } else {
                range.0 < 0.0 && v >= range.0 - 2.0 * span
            }
        })
        .collect();
    let lo = lines.iter().fold(range.0, |a, &v| a.min(v - 0.05 * span));
    let hi = lines.iter().fold(range.1, |a, &v| a.max(v + 0.05 * span));
    ((lo, hi), lines)
}

fn time_range(run: &Run<'_>) -> (f64, f64) {
    (run.samples.first().map_or(0.0, |s| s.t), run.samples.last().map_or(1.0, |s| s.t).max(1e-9))
}

/// A tick label of an axis spanning `span`: the decimals of a tick step of about a
/// tenth of the span (the smallest 1, 2 or 5 × 10ᵏ), more where the value needs
/// them (plotters may step finer), and a value that rounds to zero reads `0`,
/// `0.0`, … (never `-0.0`).
fn tick(v: f64, span: f64) -> String {
    let raw = span / 10.0;
    let decimals = if raw > 0.0 && raw.is_finite() {
        let p = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|m| m * p)
            .find(|&s| s >= raw * (1.0 - 1e-9))
            .unwrap_or(10.0 * p);
        (-step.log10().floor()).clamp(0.0, 9.0) as usize
    } else {
        2
    };
    let exact = |d: usize| format!("{v:.d$}").parse::<f64>().is_ok_and(|r| (r - v).abs() <= 1e-3 * span);
    let d = (decimals..decimals + 3).find(|&d| exact(d)).unwrap_or(decimals + 3);
    let s = format!("{v:.d$}");
    match s.strip_prefix('-') {
        Some(zero) if zero.bytes().all(|b| matches!(b, b'0' | b'.')) => zero.to_string(),
        _ => s,
    }
}

/// The mesh every panel uses: a light major grid only, and [`tick`] labels.
fn mesh<DB: DrawingBackend>(
    chart: &mut PlaneChart<'_, DB>,
    style: &Style,
    x_desc: &str,
    y_desc: &str,
    (x_span, y_span): (f64, f64),
) -> PlotResult {
    let fx = move |v: &f64| tick(*v, x_span);
    let fy = move |v: &f64| tick(*v, y_span);
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(TRANSPARENT)
        .label_style(style.font(-2.0))
        .axis_desc_style(style.font(-1.0))
        .bold_line_style(BLACK.mix(0.12))
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .x_desc(x_desc);
    if !y_desc.is_empty() {
        mesh.y_desc(y_desc);
    }
    mesh.draw().map_err(err)
}

/// Panel (a) keeps equal scales on both axes — the shape of a formation is its
/// geometry — unless that leaves the data less than [`MIN_FILL`] of the shorter
/// axis (a narrow formation along a long straight path would be a flat line); then
/// the shorter axis is stretched so the data fills that much, and the caption says
/// by how much. An inset would draw the same data twice at a smaller scale.
const MIN_FILL: f64 = 0.3;

/// Each robot's desired path over the parameter range it covered.
pub(crate) fn desired_paths(run: &Run<'_>) -> Vec<Vec<(f64, f64)>> {
    (0..run.formation.robots.len())
        .map(|i| {
            let (s_lo, s_hi) = padded(run.samples.iter().map(|s| s.robots[i].s));
            (0..=400)
                .map(|k| {
                    let s = s_lo + (s_hi - s_lo) * k as f64 / 400.0;
                    let p = run.formation.robots[i].path.derivatives(s, 0)[0];
                    (p.x, p.y)
                })
                .collect()
        })
        .collect()
}

/// The plane's ranges of a drawing of the paths, and how much the y axis is
/// stretched against equal scales (1: equal).
pub(crate) struct View {
    pub(crate) x: (f64, f64),
    pub(crate) y: (f64, f64),
    pub(crate) stretch: f64,
}

/// The view of the trajectories, the `desired` paths and `extra` points in a
/// plotting area of `size` pixels: equal scales, widening the shorter range to the
/// area's aspect, at most until the data fills [`MIN_FILL`] of it.
pub(crate) fn view(
    run: &Run<'_>,
    desired: &[Vec<(f64, f64)>],
    extra: &[(f64, f64)],
    size: (f64, f64),
) -> View {
    let points = || {
        run.samples
            .iter()
            .flat_map(|s| s.robots.iter().map(|r| (r.x, r.y)))
            .chain(desired.iter().flatten().copied())
            .chain(extra.iter().copied())
    };
    let ((x0, x1), (y0, y1)) = (padded(points().map(|p| p.0)), padded(points().map(|p| p.1)));
    let aspect = size.0.max(1.0) / size.1.max(1.0);
    let (xc, yc, xs, ys) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0, x1 - x0, y1 - y0);
    let (wx, wy) = if xs / ys > aspect {
        (xs, (xs / aspect).min(ys / MIN_FILL))
    } else {
        ((ys * aspect).min(xs / MIN_FILL), ys)
    };
    View { x: (xc - wx / 2.0, xc + wx / 2.0), y: (yc - wy / 2.0, yc + wy / 2.0), stretch: (wx / wy) / aspect }
}

/// A tie between a snapshot line drawn by plotters and what it shows: its points in
/// pixels as the SVG writes them, and the attributes of the `<g>` that wraps it.
pub struct Mark {
    points: String,
    attributes: String,
}

/// (a): desired paths (thin) and trajectories (thick); at each instant the robots
/// as oriented triangles joined by a thin line in the order of `plot { shape }`,
/// and the desired formation (dashed) where the robots are off it.
fn paths_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<'_>,
    instants: &[usize],
) -> Result<Vec<Mark>, String> {
    let desired = desired_paths(run);
    let formations: Vec<Option<Vec<(f64, f64)>>> =
        instants.iter().map(|&idx| off_paths(run, idx).then(|| desired_formation(run, idx))).collect();
    let mut extra: Vec<(f64, f64)> = formations.iter().flatten().flatten().copied().collect();
    // The circles' inflated discs are in the view (walls run across it).
    for o in run.safety.iter().flat_map(|f| f.obstacles.iter().map(move |o| (o, f.radius))) {
        if let (Obstacle::Circle { centre, radius }, r) = o {
            let k = radius + r / 2.0;
            extra.extend([(centre.x - k, centre.y - k), (centre.x + k, centre.y + k)]);
        }
    }
    let (w, h) = area.dim_in_pixel();
    let View { x: (xa, xb), y: (ya, yb), stretch } =
        view(run, &desired, &extra, (w as f64 - 80.0, h as f64 - 80.0));
    let (wx, wy) = (xb - xa, yb - ya);
    let caption = if stretch > 1.01 {
        format!("(a) paths and formation (y stretched ×{stretch:.1}: not to scale)")
    } else if stretch < 0.99 {
        format!("(a) paths and formation (x stretched ×{:.1}: not to scale)", 1.0 / stretch)
    } else {
        "(a) desired paths, trajectories and formation".to_string()
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, run.style.font(4.0))
        .margin(10)
        .x_label_area_size(run.style.scaled(35))
        .y_label_area_size(run.style.scaled(50))
        .build_cartesian_2d(xa..xb, ya..yb)
        .map_err(err)?;
    mesh(&mut chart, &run.style, "x (m)", "y (m)", (wx, wy))?;
    let mut marks = Vec::new();
    if let Some(spec) = &run.safety {
        obstacles(&mut chart, spec, ((xa, xb), (ya, yb)), &mut marks)?;
    }
    for (i, path) in desired.iter().enumerate() {
        let c = colour(i);
        chart.draw_series(LineSeries::new(path.iter().copied(), c.mix(0.45).stroke_width(1))).map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                run.samples.iter().map(|s| (s.robots[i].x, s.robots[i].y)),
                c.stroke_width(2),
            ))
            .map_err(err)?;
    }
    // Pixels per metre on each axis, for headings drawn in pixel space.
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let (kx, ky) = (pw as f64 / wx, ph as f64 / wy);
    let order = shape_order(run);
    for (k, &idx) in instants.iter().enumerate() {
        let grey = shade(k, instants.len());
        let t = run.samples[idx].t;
        if let Some(f) = &formations[k] {
            let line: Vec<(f64, f64)> = order.iter().map(|&i| f[i]).collect();
            chart
                .draw_series(DashedLineSeries::new(line.iter().copied(), 5, 3, grey.stroke_width(1)))
                .map_err(err)?;
            chart
                .draw_series(f.iter().map(|&p| Circle::new(p, 3, RGBColor(120, 120, 120).stroke_width(1))))
                .map_err(err)?;
        }
        let robots = &run.samples[idx].robots;
        let line: Vec<(f64, f64)> = order.iter().map(|&i| (robots[i].x, robots[i].y)).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(line.clone(), grey.stroke_width(1))))
            .map_err(err)?;
        marks.push(Mark {
            points: line.iter().fold(String::new(), |mut s, p| {
                let (px, py) = chart.backend_coord(p);
                s.push_str(&format!("{px},{py} "));
                s
            }),
            attributes: format!(
                "class=\"snapshot\" data-t=\"{}\" data-robots=\"{}\" data-positions=\"{}\"",
                seconds(t),
                order.iter().map(|&i| run.formation.robots[i].name.as_str()).collect::<Vec<_>>().join(" "),
                line.iter().map(|p| format!("{:.6},{:.6}", p.0, p.1)).collect::<Vec<_>>().join(" ")
            ),
        });
        draw_robots(&mut chart, robots, (kx, ky))?;
    }
    Ok(marks)
}

/// Points of a line in the plane.
type Polyline = Vec<(f64, f64)>;

/// The grey of the obstacles.
const OBSTACLE: RGBColor = RGBColor(90, 90, 90);
/// The fill of the time intervals where the safety filter acted.
pub(crate) const ACTIVE_FILL: RGBColor = RGBColor(232, 232, 232);

/// The safety filter's obstacles in panel (a): each circle of radius ρ solid and the
/// circle of radius ρ + r/2 that the robots' centres keep outside dashed; each wall
/// as a solid line across the view and, dashed, the line r/2 into the free side.
fn obstacles<DB: DrawingBackend>(
    chart: &mut PlaneChart<'_, DB>,
    spec: &SafetySpec,
    ((xa, xb), (ya, yb)): ((f64, f64), (f64, f64)),
    marks: &mut Vec<Mark>,
) -> Result<(), String> {
    for (k, o) in spec.obstacles.iter().enumerate() {
        let (solid, inflated, kind): (Polyline, Polyline, &str) = match *o {
            Obstacle::Circle { centre, radius } => {
                let ring = |r: f64| -> Vec<(f64, f64)> {
                    (0..=96)
                        .map(|j| {
                            let a = j as f64 * std::f64::consts::TAU / 96.0;
                            (centre.x + r * a.cos(), centre.y + r * a.sin())
                        })
                        .collect()
                };
                (ring(radius), ring(radius + spec.radius / 2.0), "circle")
            }
            Obstacle::Wall { point, normal } => {
                let (tx, ty) = (-normal.y, normal.x);
                // Along the wall, as far as the view's corners reach.
                let along = |px: f64, py: f64| {
                    [(xa, ya), (xa, yb), (xb, ya), (xb, yb)]
                        .iter()
                        .map(|&(cx, cy)| (cx - px) * tx + (cy - py) * ty)
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
                };
                let line = |offset: f64| -> Vec<(f64, f64)> {
                    let (px, py) = (point.x + offset * normal.x, point.y + offset * normal.y);
                    let (lo, hi) = along(px, py);
                    vec![(px + lo * tx, py + lo * ty), (px + hi * tx, py + hi * ty)]
                };
                (line(0.0), line(spec.radius / 2.0), "wall")
            }
        };
        chart
            .draw_series(std::iter::once(PathElement::new(solid.clone(), OBSTACLE.stroke_width(2))))
            .map_err(err)?;
        chart.draw_series(DashedLineSeries::new(inflated, 5, 4, OBSTACLE.stroke_width(1))).map_err(err)?;
        marks.push(Mark {
            points: solid.iter().fold(String::new(), |mut s, p| {
                let (px, py) = chart.backend_coord(p);
                s.push_str(&format!("{px},{py} "));
                s
            }),
            attributes: format!("class=\"obstacle\" data-kind=\"{kind}\" data-index=\"{k}\""),
        });
    }
    Ok(())
}

/// The maximal time intervals over which the samples have `safety.active = 1`.
pub(crate) fn active_intervals(samples: &[Sample]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start: Option<f64> = None;
    let mut last = 0.0;
    for s in samples {
        let active = s.safety.is_some_and(|f| f.active == 1);
        match (active, start) {
            (true, None) => start = Some(s.t),
            (false, Some(t0)) => {
                out.push((t0, s.t));
                start = None;
            }
            _ => {}
        }
        last = s.t;
    }
    if let Some(t0) = start {
        out.push((t0, last));
    }
    out
}

/// Wraps each mark's polyline in `<g ATTRIBUTES>…</g>`, so that a reader (and the
/// tests) can tell which line is which snapshot and what it joins.
fn annotate(svg: String, marks: &[Mark]) -> String {
    let mut out = svg;
    let mut from = 0;
    for m in marks {
        let needle = format!("points=\"{}\"", m.points);
        let Some(at) = out[from..].find(&needle).map(|p| p + from) else { continue };
        let (Some(open), Some(close)) = (out[..at].rfind('<'), out[at..].find("/>").map(|p| p + at + 2))
        else {
            continue;
        };
        let g = format!("<g {}>", m.attributes);
        out.insert_str(close, "</g>");
        out.insert_str(open, &g);
        from = close + g.len() + 4;
    }
    out
}

/// A time series per robot, clamped to a range that clips an initial transient;
/// thin black lines at ±`limit` when given and near the data (else the caption
/// says the limit is off the scale).
fn error_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<'_>,
    title: &str,
    y_desc: &str,
    limit: Option<f64>,
    value: impl Fn(&Sample, usize) -> f64,
) -> PlotResult {
    let n = run.formation.robots.len();
    let value = &value;
    let series: Vec<Series<'_>> = (0..n)
        .map(|i| Series { robot: i, dashed: false, value: Box::new(move |s: &Sample| value(s, i)) })
        .collect();
    series_panel(area, run, title, y_desc, limit, &series)
}

/// One line of a time-series panel.
struct Series<'f> {
    robot: usize,
    dashed: bool,
    value: Box<dyn Fn(&Sample) -> f64 + 'f>,
}

fn series_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<'_>,
    title: &str,
    y_desc: &str,
    limit: Option<f64>,
    series: &[Series<'_>],
) -> PlotResult {
    let values: Vec<f64> = series.iter().flat_map(|l| run.samples.iter().map(|s| (l.value)(s))).collect();
    let (range, clipped) = robust_range(&values);
    let ((y0, y1), lines) = with_limit(range, limit);
    let mut caption = title.to_string();
    if clipped {
        caption.push_str(" (initial transient clipped)");
    }
    if let (Some(l), true) = (limit, lines.is_empty()) {
        caption.push_str(&format!(" (limit ±{l} off the scale)"));
    }
    let (t0, t1) = time_range(run);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, run.style.font(4.0))
        .margin(10)
        .x_label_area_size(run.style.scaled(35))
        .y_label_area_size(run.style.scaled(60))
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(err)?;
    mesh(&mut chart, &run.style, "t (s)", y_desc, (t1 - t0, y1 - y0))?;
    // Where the safety filter acted, shaded behind the lines.
    let active = active_intervals(run.samples);
    chart
        .draw_series(active.iter().map(|&(a, b)| Rectangle::new([(a, y0), (b, y1)], ACTIVE_FILL.filled())))
        .map_err(err)?;
    for l in series {
        let c = colour(l.robot);
        // Clamp to the drawn range so a clipped transient shows as a line at the edge.
        let points = run.samples.iter().map(|s| (s.t, (l.value)(s).clamp(y0, y1)));
        if l.dashed {
            chart.draw_series(DashedLineSeries::new(points, 6, 4, c.stroke_width(2))).map_err(err)?;
        } else {
            chart.draw_series(LineSeries::new(points, c.stroke_width(2))).map_err(err)?;
        }
    }
    for v in lines {
        chart
            .draw_series(DashedLineSeries::new([(t0, v), (t1, v)], 8, 4, BLACK.stroke_width(1)))
            .map_err(err)?;
    }
    Ok(())
}

/// (e): `sqrt(Σ(sᵢ − s₀)²)`, from 0.
fn sync_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, run: &Run<'_>) -> PlotResult {
    let (t0, t1) = time_range(run);
    let values: Vec<(f64, f64)> = run.samples.iter().map(|s| (s.t, s.sync_error())).collect();
    let (y0, y1) = padded(values.iter().map(|v| v.1));
    let y0 = y0.min(0.0);
    let mut chart = ChartBuilder::on(area)
        .caption("(e) path-parameter error: 0 when the robots are in step", run.style.font(4.0))
        .margin(10)
        .x_label_area_size(run.style.scaled(35))
        .y_label_area_size(run.style.scaled(60))
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(err)?;
    mesh(&mut chart, &run.style, "t (s)", "√Σ(sᵢ − s₀)²  (unit of s)", (t1 - t0, y1 - y0))?;
    chart.draw_series(LineSeries::new(values, BLACK.stroke_width(2))).map_err(err)?;
    Ok(())
}

/// (g): wheel torques per robot, right solid and left dashed (readable in grey),
/// clipped like the velocity panel; lines at ±`limit`.
fn torque_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<'_>,
    limit: Option<f64>,
) -> PlotResult {
    let mut series = Vec::new();
    for i in 0..run.formation.robots.len() {
        series.push(Series {
            robot: i,
            dashed: false,
            value: Box::new(move |s: &Sample| s.dynamic[i].tau_r),
        });
        series.push(Series { robot: i, dashed: true, value: Box::new(move |s: &Sample| s.dynamic[i].tau_l) });
    }
    series_panel(area, run, "(g) wheel torques (right solid, left dashed)", "τ (N m)", limit, &series)
}

/// (h): each estimate Θ̂ⱼ per robot, with the true value as a black line.
fn estimates_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, run: &Run<'_>) -> PlotResult {
    // Plain names: the committed font's renderer drops combining accents (M̄, Θ̂).
    const NAMES: [&str; 6] = [
        "m_c·a (kg m)",
        "mass term M11 (kg)",
        "inertia term M22 (kg m²)",
        "damping D11 (N s/m)",
        "damping D12 (N s)",
        "damping D22 (N m s)",
    ];
    let area =
        area.titled("(h) parameter estimates (true values in black)", run.style.font(6.0)).map_err(err)?;
    let (t0, t1) = time_range(run);
    for (j, sub) in area.split_evenly((2, 3)).iter().enumerate() {
        let truth: Vec<f64> = run.true_theta.iter().flatten().map(|th| th[j]).collect();
        let (y0, y1) = padded(
            run.samples
                .iter()
                .flat_map(|s| s.dynamic.iter().map(|d| d.theta_hat[j]))
                .chain(truth.iter().copied()),
        );
        let mut chart = ChartBuilder::on(sub)
            .caption(NAMES[j], run.style.font(2.0))
            .margin(8)
            .x_label_area_size(run.style.scaled(30))
            .y_label_area_size(run.style.scaled(55))
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(err)?;
        mesh(&mut chart, &run.style, "t (s)", "", (t1 - t0, y1 - y0))?;
        for i in 0..run.formation.robots.len() {
            chart
                .draw_series(LineSeries::new(
                    run.samples.iter().map(|s| (s.t, s.dynamic[i].theta_hat[j])),
                    colour(i).stroke_width(2),
                ))
                .map_err(err)?;
        }
        for v in truth {
            chart.draw_series(LineSeries::new([(t0, v), (t1, v)], BLACK.stroke_width(1))).map_err(err)?;
        }
    }
    Ok(())
}

/// The snapshots of panel (a): at 0, ¼, ½, ¾ and the end of the run.
const SNAPSHOTS: usize = 5;

/// At most about [`MAX_POINTS`] samples per series, keeping every sample of the first
/// 2 % of the run (where the transients are), the snapshots' and the last one:
/// figures stay small and look the same. Returns the samples and the snapshots'
/// indices among them.
fn thin(samples: &[Sample]) -> (Vec<Sample>, Vec<usize>) {
    let n = samples.len();
    let snapshots: Vec<usize> = (0..SNAPSHOTS).map(|k| n.saturating_sub(1) * k / (SNAPSHOTS - 1)).collect();
    let mut snapshots_kept = snapshots.clone();
    snapshots_kept.dedup();
    if n <= MAX_POINTS {
        return (samples.to_vec(), snapshots_kept);
    }
    let (t0, t1) = (samples[0].t, samples[n - 1].t);
    let early = t0 + 0.02 * (t1 - t0);
    let stride = n.div_ceil(MAX_POINTS);
    let kept: Vec<usize> = (0..n)
        .filter(|&k| samples[k].t <= early || k % stride == 0 || k == n - 1 || snapshots.contains(&k))
        .collect();
    let instants = snapshots_kept.iter().filter_map(|k| kept.binary_search(k).ok()).collect();
    (kept.iter().map(|&k| samples[k].clone()).collect(), instants)
}

/// Samples per series in a figure (before the transient is added back).
const MAX_POINTS: usize = 600;

/// Writes every figure of `run` into `dir` as `STEM-FIGURE.svg` / `.png`, each to a
/// temporary name renamed when complete. Returns the files written.
pub fn write_figures(
    dir: &Path,
    stem: &str,
    run: &Run<'_>,
    formats: &[ImageFormat],
) -> Result<Vec<PathBuf>, String> {
    register_font()?;
    if run.samples.is_empty() {
        return Err("the run has no samples to plot".into());
    }
    let (thinned, instants) = thin(run.samples);
    let run = &Run {
        formation: run.formation,
        samples: &thinned,
        true_theta: run.true_theta.clone(),
        shape: run.shape.clone(),
        style: run.style,
        safety: run.safety.clone(),
    };
    let dynamic = run.samples.first().is_some_and(|s| !s.dynamic.is_empty());
    let mut written = Vec::new();
    for (figure, size) in figures(dynamic, run.style.size) {
        // One SVG document per figure; the PNG is that document rasterised.
        let mut svg = String::new();
        let marks;
        {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            marks = draw(&root, figure, run, &instants)?;
            root.present().map_err(err)?;
        }
        let svg = annotate(svg, &marks);
        for &format in formats {
            let target = dir.join(format!("{stem}-{figure}.{}", format.extension()));
            let tmp = dir.join(format!(".{stem}-{figure}.tmp-{}.{}", std::process::id(), format.extension()));
            let bytes = match format {
                ImageFormat::Svg => Ok(svg.clone().into_bytes()),
                ImageFormat::Png => crate::raster::png(&svg, (run.style.dpi / 96.0) as f32),
            };
            let result = bytes.and_then(|b| std::fs::write(&tmp, b).map_err(|e| e.to_string()));
            if let Err(e) = result.and_then(|()| std::fs::rename(&tmp, &target).map_err(|e| e.to_string())) {
                let _ = std::fs::remove_file(&tmp);
                return Err(format!("cannot write `{}`: {e}", target.display()));
            }
            written.push(target);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_show_the_step_and_never_minus_zero() {
        assert_eq!(tick(-0.00001, 0.1), "0.00");
        assert_eq!(tick(-1e-17, 8.0), "0");
        assert_eq!(tick(0.5, 5.2), "0.5", "plotters may step by 0.5 over 5.2");
        assert_eq!(tick(2.0, 5.2), "2");
        assert_eq!(tick(0.0015, 0.004), "0.0015");
        assert_eq!(tick(-3.0, 8.0), "-3");
    }

    #[test]
    fn seconds_drop_trailing_zeros() {
        assert_eq!(seconds(7.5), "7.5");
        assert_eq!(seconds(30.0), "30");
        assert_eq!(seconds(-0.0), "0");
    }
}
