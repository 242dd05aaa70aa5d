//! `formation plot`: the structure of the figures (not their pixels) — the
//! formation's snapshots in panel (a), tick labels, the clipped torque panel — and
//! the run summary it prints.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn formation(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run formation")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-plot-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `formation plot FILE --out DIR --format svg EXTRA…` and checks it succeeded.
fn plot(file: &str, dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["plot", file, "--out", dir.to_str().unwrap(), "--format", "svg"];
    args.extend(extra);
    let o = formation(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    o
}

/// The value of `name="…"` in the tag `tag`.
fn attribute<'a>(tag: &'a str, name: &str) -> &'a str {
    let key = format!("{name}=\"");
    let start = tag.find(&key).unwrap_or_else(|| panic!("no {name} in {tag}")) + key.len();
    &tag[start..start + tag[start..].find('"').unwrap()]
}

fn pairs(text: &str) -> Vec<(f64, f64)> {
    text.split_whitespace()
        .map(|p| {
            let (x, y) = p.split_once(',').expect("x,y");
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect()
}

/// The text of every `<text>` element.
fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .map(|t| t[t.find('>').unwrap() + 1..t.find("</text>").unwrap()].trim().to_string())
        .collect()
}

/// The trajectory of `file` as CSV rows, with its header.
fn trajectory(file: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let o = formation(&["simulate", file, "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_string).collect();
    (header, lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect())
}

#[test]
fn panel_a_draws_the_v_at_the_stated_instants_in_the_order_of_plot_shape() {
    let dir = temp_dir("v5");
    let file = "tests/inputs/plot/v5.formation";
    let o = plot(file, &dir, &[]);
    // The run summary `simulate` prints comes first.
    assert!(stderr(&o).contains("final errors at t = 40"), "{}", stderr(&o));
    let svg = std::fs::read_to_string(dir.join("v5-a-paths.svg")).unwrap();
    let groups: Vec<&str> = svg.split("<g class=\"snapshot\"").skip(1).collect();
    assert_eq!(groups.len(), 5, "one snapshot per instant");
    let (header, rows) = trajectory(file);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let order = ["l2", "l1", "lead", "r1", "r2"];
    for (k, g) in groups.iter().enumerate() {
        let t: f64 = attribute(g, "data-t").parse().unwrap();
        assert!((t - 10.0 * k as f64).abs() < 1e-9, "instant {k} at t = {t}");
        assert_eq!(attribute(g, "data-robots"), order.join(" "));
        assert!(texts(&svg).contains(&format!("t = {t} s")), "the legend states t = {t} s");
        // The positions are the robots' at that time, in the shape's order.
        let row = rows.iter().find(|r| (r[0] - t).abs() < 1e-9).expect("a row at t");
        let positions = pairs(attribute(g, "data-positions"));
        for (name, p) in order.iter().zip(&positions) {
            let (x, y) = (row[col(&format!("{name}.x"))], row[col(&format!("{name}.y"))]);
            assert!((p.0 - x).abs() < 1e-5 && (p.1 - y).abs() < 1e-5, "{name} at t = {t}: {p:?} vs {x}, {y}");
        }
        // The polyline inside joins exactly those positions: an affine map with
        // equal scales (x right, y up) takes them to its pixels.
        let line = &g[..g.find("</g>").unwrap()];
        assert!(line.contains("<polyline"), "{line}");
        let px = pairs(attribute(line, "points"));
        assert_eq!(px.len(), 5, "open: five vertices");
        let (a, b) = (0, 4);
        let dist = |u: (f64, f64), v: (f64, f64)| (u.0 - v.0).hypot(u.1 - v.1);
        let scale = dist(px[b], px[a]) / dist(positions[b], positions[a]);
        for (q, p) in px.iter().zip(&positions) {
            assert!((q.0 - px[a].0 - scale * (p.0 - positions[a].0)).abs() < 3.0, "x of {q:?}");
            assert!((q.1 - px[a].1 + scale * (p.1 - positions[a].1)).abs() < 3.0, "y of {q:?}");
        }
    }
    // Five robots as triangles at each instant.
    assert!(svg.matches("<polygon").count() >= 25);
    std::fs::remove_dir_all(dir).ok();
}

/// The tick labels of a panel that are numbers.
fn numbers(svg: &str) -> Vec<(String, f64)> {
    texts(svg).into_iter().filter_map(|t| t.parse::<f64>().ok().map(|v| (t, v))).collect()
}

#[test]
fn no_tick_label_reads_minus_zero() {
    let dir = temp_dir("zero");
    for stem in ["etsro-experiment1", "diamond-circle"] {
        plot(&format!("examples/{stem}.formation"), &dir, &[]);
        for panel in ["c-ye", "d-thetae", "overview"] {
            let svg = std::fs::read_to_string(dir.join(format!("{stem}-{panel}.svg"))).unwrap();
            let labels = numbers(&svg);
            assert!(labels.iter().any(|(_, v)| *v == 0.0), "{stem} {panel}: a zero tick");
            for (text, v) in labels {
                assert!(!(v == 0.0 && text.starts_with('-')), "{stem} {panel}: tick `{text}`");
            }
        }
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_torque_panel_spans_the_steady_torques_not_the_spike() {
    let dir = temp_dir("torques");
    let file = "examples/etsro-experiment1.formation";
    plot(file, &dir, &[]);
    let svg = std::fs::read_to_string(dir.join("etsro-experiment1-g-torques.svg")).unwrap();
    assert!(svg.contains("initial transient clipped"), "the caption says so");
    assert!(
        svg.contains("left wheel τ_L") && svg.contains("right wheel τ_R"),
        "the legend tells the wheels apart"
    );
    let (header, rows) = trajectory(file);
    let torques: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].ends_with(".tau_r") || header[i].ends_with(".tau_l"))
        .collect();
    let spike = rows.iter().flat_map(|r| torques.iter().map(|&i| r[i].abs())).fold(0.0, f64::max);
    let steady = rows
        .iter()
        .filter(|r| r[0] >= 5.0)
        .flat_map(|r| torques.iter().map(|&i| r[i].abs()))
        .fold(0.0, f64::max);
    assert!(spike > 5.0 * steady, "the example has a spike: {spike} vs {steady}");
    // The y ticks (those with decimals; the t ticks are 0, 5, …, 40) reach the
    // steady torques and stop well short of the spike.
    let top =
        numbers(&svg).into_iter().filter(|(t, _)| t.contains('.')).map(|(_, v)| v).fold(f64::MIN, f64::max);
    assert!(top >= 0.8 * steady && top < 0.5 * spike, "top tick {top}: steady {steady}, spike {spike}");
    std::fs::remove_dir_all(dir).ok();
}

/// The frames of a GIF: their count, the screen's size and each frame's delay.
fn gif_frames(path: &Path) -> (usize, (u16, u16), Vec<u16>) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::Indexed);
    let mut decoder = options.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let size = (decoder.width(), decoder.height());
    let mut delays = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert_eq!((frame.width, frame.height), size, "every frame fills the screen");
        delays.push(frame.delay);
    }
    (delays.len(), size, delays)
}

#[test]
fn animate_writes_a_gif_of_the_stated_frames_and_size() {
    let dir = temp_dir("gif");
    let file = "tests/inputs/plot/v5.formation";
    let o = plot(file, &dir, &["--animate", "--fps", "10", "--duration", "4", "--t-end", "8"]);
    assert!(stderr(&o).contains("v5-animation.gif"), "{}", stderr(&o));
    let (frames, size, delays) = gif_frames(&dir.join("v5-animation.gif"));
    assert_eq!((frames, size), (40, (640, 480)));
    assert!(delays.iter().all(|&d| d == 10), "10 fps: 1/10 s per frame");
    // Defaults: 20 fps for 10 s.
    plot(file, &dir, &["--animate", "--t-end", "4"]);
    assert_eq!(gif_frames(&dir.join("v5-animation.gif")).0, 200);
    // More than 600 frames: subsampled, and said so.
    let o = plot(file, &dir, &["--animate", "--fps", "50", "--duration", "20", "--t-end", "4"]);
    let (frames, _, delays) = gif_frames(&dir.join("v5-animation.gif"));
    assert_eq!(frames, 600);
    assert!(delays.iter().all(|&d| d == 3), "{:?}", &delays[..3]);
    assert!(stderr(&o).contains("1000 frames asked for"), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_animation_options_are_usage_errors_before_any_work() {
    let out = std::env::temp_dir().join(format!("formation-plot-{}-never", std::process::id()));
    let out = out.to_str().unwrap();
    let file = "tests/inputs/plot/v5.formation";
    for (args, message) in [
        (vec!["--animate", "--fps", "0"], "--fps must be a whole number from 1 to 100"),
        (vec!["--animate", "--fps", "-3"], "--fps must be a whole number from 1 to 100"),
        (vec!["--animate", "--fps", "1000"], "--fps must be a whole number from 1 to 100"),
        (vec!["--animate", "--duration", "0"], "--duration must be from 0.01 to 3600 seconds"),
        (vec!["--animate", "--duration", "nan"], "--duration must be from 0.01 to 3600 seconds"),
        (vec!["--animate", "--duration", "-1"], "--duration must be from 0.01 to 3600 seconds"),
        (vec!["--fps", "10"], "--fps applies to --animate"),
        (vec!["--duration", "3"], "--duration applies to --animate"),
    ] {
        let mut all = vec!["plot", file, "--out", out];
        all.extend(&args);
        let o = formation(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(message), "{args:?}: {}", stderr(&o));
        assert!(!Path::new(out).exists(), "{args:?}: nothing is written");
    }
    // Not a number at all: clap's usage error.
    let o = formation(&["plot", file, "--out", out, "--animate", "--fps", "fast"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// The `width` and `height` attributes of an SVG's root.
fn svg_size(svg: &str) -> (u32, u32) {
    let root = &svg[..svg.find('>').unwrap()];
    (attribute(root, "width").parse().unwrap(), attribute(root, "height").parse().unwrap())
}

#[test]
fn png_is_the_svg_rasterised_antialiased_at_the_chosen_size_and_dpi() {
    let dir = temp_dir("png");
    let file = "tests/inputs/plot/v5.formation";
    let mut args = vec!["plot", file, "--out", dir.to_str().unwrap(), "--t-end", "10"];
    args.extend(["--size", "600x300", "--dpi", "192", "--font-size", "12"]);
    let o = formation(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for (panel, expected) in [("b-xe", (600, 300)), ("overview", (1200, 600))] {
        let svg = std::fs::read_to_string(dir.join(format!("v5-{panel}.svg"))).unwrap();
        assert_eq!(svg_size(&svg), expected, "{panel}: --size is a single panel's");
    }
    for panel in ["a-paths", "overview"] {
        let svg = std::fs::read_to_string(dir.join(format!("v5-{panel}.svg"))).unwrap();
        let (w, h) = svg_size(&svg);
        let decoder = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(dir.join(format!("v5-{panel}.png"))).unwrap(),
        ));
        let mut reader = decoder.read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((info.width, info.height), (2 * w, 2 * h), "{panel}: 192 dpi is twice the SVG");
        // Antialiasing: the edges of the robots' lines mix their colours with the
        // white ground in many steps (a colour's own channels near 255 say nothing).
        let channels = info.color_type.samples();
        let robots = [[31.0, 119.0, 180.0], [214.0, 39.0, 40.0], [44.0, 160.0, 44.0], [255.0, 127.0, 14.0]];
        let mut mixes = std::collections::BTreeSet::new();
        for p in pixels.chunks_exact(channels) {
            for c in &robots {
                let a: Vec<f64> = (0..3)
                    .filter(|&k| 255.0 - c[k] > 50.0)
                    .map(|k| (255.0 - p[k] as f64) / (255.0 - c[k]))
                    .collect();
                if a.iter().all(|x| (x - a[0]).abs() < 0.05) && a[0] > 0.1 && a[0] < 0.9 {
                    mixes.insert([p[0], p[1], p[2]]);
                }
            }
        }
        assert!(mixes.len() >= 20, "{panel}: {} intermediate colours", mixes.len());
    }
    // Bad values are usage errors before any work.
    for (flag, value, message) in [
        ("--size", "600", "--size must be WxH"),
        ("--size", "10x10", "--size must be WxH"),
        ("--dpi", "0", "--dpi must be from 24 to 600"),
        ("--font-size", "nan", "--font-size must be from 6 to 48"),
    ] {
        let o = formation(&["plot", file, "--out", "/nonexistent/never", flag, value]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}");
        assert!(stderr(&o).contains(message), "{flag} {value}: {}", stderr(&o));
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn limits_are_drawn_when_the_file_has_them_and_quiet_drops_the_summary() {
    let dir = temp_dir("limits");
    let o = plot("examples/etsro-limits.formation", &dir, &["--t-end", "3", "--quiet"]);
    assert!(!stderr(&o).contains("final errors"), "{}", stderr(&o));
    let f = std::fs::read_to_string(dir.join("etsro-limits-f-velocity.svg")).unwrap();
    assert!(texts(&f).iter().any(|t| t == "limit ±1 m/s"), "(f) shows v_max");
    let g = std::fs::read_to_string(dir.join("etsro-limits-g-torques.svg")).unwrap();
    assert!(texts(&g).iter().any(|t| t == "limit ±1.5 N m"), "(g) shows tau_max");
    // τ_max = 1.5 N m is far above torques of about 0.2 N m: said, not drawn.
    assert!(texts(&g).iter().any(|t| t.contains("(limit ±1.5 off the scale)")), "{:?}", texts(&g));
    // A file without limits has no limit lines.
    plot("tests/inputs/plot/v5.formation", &dir, &["--t-end", "3"]);
    let f = std::fs::read_to_string(dir.join("v5-f-velocity.svg")).unwrap();
    assert!(!texts(&f).iter().any(|t| t.contains("limit")));
    std::fs::remove_dir_all(dir).ok();
}
