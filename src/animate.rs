//! `formation plot --animate`: the run as a GIF — the robots as oriented triangles
//! moving along their trajectories with trails, their desired positions, the
//! formation polygon and a time stamp. Each frame is drawn by plotters as SVG,
//! rasterised like the PNG figures, and encoded by the pure-Rust `gif` crate with a
//! fixed palette.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::plot::{colour, desired_paths, draw_robots, shape_order, view, Run, View};

/// The most frames an animation has; longer ones are subsampled.
pub const MAX_FRAMES: usize = 600;

/// The frame size in pixels.
pub const FRAME_SIZE: (u32, u32) = (640, 480);

/// How an animation is timed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Frames per second asked for.
    pub fps: u32,
    /// Length of the animation in seconds.
    pub duration: f64,
}

/// The default length: the run compressed to 10 s.
pub const DEFAULT_DURATION: f64 = 10.0;

/// The frames of an animation: the sample shown by each and the delay between
/// frames in hundredths of a second (GIF's unit).
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Sample index per frame.
    pub frames: Vec<usize>,
    /// Delay of each frame (1/100 s).
    pub delay: u16,
    /// Set when the frames asked for exceed [`MAX_FRAMES`]: how many were asked for.
    pub subsampled_from: Option<usize>,
}

/// The frames of `timing` over samples at `times`: evenly spaced in time, each the
/// nearest sample; at most [`MAX_FRAMES`] (the delay grows to keep the duration).
pub fn plan(times: &[f64], timing: Timing) -> Plan {
    let asked = ((timing.duration * timing.fps as f64).round() as usize).max(1);
    let count = asked.min(MAX_FRAMES);
    let (t0, t1) = (times.first().copied().unwrap_or(0.0), times.last().copied().unwrap_or(0.0));
    let frames = (0..count)
        .map(|k| {
            let t = if count == 1 { t1 } else { t0 + (t1 - t0) * k as f64 / (count - 1) as f64 };
            let i = times.partition_point(|&s| s < t).min(times.len().saturating_sub(1));
            // The nearer of the samples either side of t.
            if i > 0 && (t - times[i - 1]) < (times[i] - t) {
                i - 1
            } else {
                i
            }
        })
        .collect();
    let delay = (100.0 * timing.duration / count as f64).round().clamp(1.0, u16::MAX as f64) as u16;
    Plan { frames, delay, subsampled_from: (asked > count).then_some(asked) }
}

/// Writes `DIR/STEM-animation.gif` of `run` (to a temporary name renamed when
/// complete). Returns the file and the plan it followed.
pub fn write_animation(
    dir: &Path,
    stem: &str,
    run: &Run<'_>,
    timing: Timing,
) -> Result<(PathBuf, Plan), String> {
    crate::plot::register_font()?;
    let times: Vec<f64> = run.samples.iter().map(|s| s.t).collect();
    if times.is_empty() {
        return Err("the run has no samples to animate".into());
    }
    let plan = plan(&times, timing);
    let target = dir.join(format!("{stem}-animation.gif"));
    let tmp = dir.join(format!(".{stem}-animation.tmp-{}.gif", std::process::id()));
    let result =
        encode(&tmp, run, &plan).and_then(|()| std::fs::rename(&tmp, &target).map_err(|e| e.to_string()));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("cannot write `{}`: {e}", target.display()));
    }
    Ok((target, plan))
}

/// The fixed palette: the robot colours, then a 6×6×6 colour cube and a grey ramp
/// for everything else (antialiased text, mixed lines). A fixed palette keeps the
/// frames' colours the same from frame to frame and the output deterministic.
fn palette() -> Vec<[u8; 3]> {
    let mut p: Vec<[u8; 3]> = (0..10).map(|i| colour(i).rgb()).map(|(r, g, b)| [r, g, b]).collect();
    for r in 0..6u8 {
        for g in 0..6u8 {
            for b in 0..6u8 {
                p.push([r * 51, g * 51, b * 51]);
            }
        }
    }
    while p.len() < 256 {
        let l = ((p.len() - 226) * 255 / 29) as u8;
        p.push([l, l, l]);
    }
    p
}

fn nearest(palette: &[[u8; 3]], c: [u8; 3]) -> u8 {
    let d = |p: &[u8; 3]| (0..3).map(|k| (p[k] as i32 - c[k] as i32).pow(2)).sum::<i32>();
    (0..palette.len()).min_by_key(|&i| d(&palette[i])).unwrap_or(0) as u8
}

fn encode(path: &Path, run: &Run<'_>, plan: &Plan) -> Result<(), String> {
    let (w, h) = FRAME_SIZE;
    let palette = palette();
    let flat: Vec<u8> = palette.iter().flatten().copied().collect();
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut encoder = gif::Encoder::new(std::io::BufWriter::new(file), w as u16, h as u16, &flat)
        .map_err(|e| e.to_string())?;
    encoder.set_repeat(gif::Repeat::Infinite).map_err(|e| e.to_string())?;
    let scene = Scene::new(run);
    let mut lookup: HashMap<[u8; 3], u8> = HashMap::new();
    for &idx in &plan.frames {
        let mut svg = String::new();
        scene.draw(&mut svg, idx)?;
        let pixmap = crate::raster::rasterise(&svg, 1.0)?;
        // Opaque pixels: premultiplied RGBA is plain RGBA.
        let indices: Vec<u8> = pixmap
            .data()
            .chunks_exact(4)
            .map(|c| {
                let c = [c[0], c[1], c[2]];
                *lookup.entry(c).or_insert_with(|| nearest(&palette, c))
            })
            .collect();
        let mut frame =
            gif::Frame { width: w as u16, height: h as u16, delay: plan.delay, ..Default::default() };
        frame.buffer = std::borrow::Cow::Owned(indices);
        encoder.write_frame(&frame).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// What every frame shares: the view, the desired paths, the trails.
struct Scene<'r, 'a> {
    run: &'r Run<'a>,
    view: View,
    desired: Vec<Vec<(f64, f64)>>,
    order: Vec<usize>,
    /// Sample indices the trails pass through (at most about 1000).
    trail: Vec<usize>,
}

impl<'r, 'a> Scene<'r, 'a> {
    fn new(run: &'r Run<'a>) -> Self {
        let desired = desired_paths(run);
        let (w, h) = FRAME_SIZE;
        let view = view(run, &desired, &[], (w as f64 - 70.0, h as f64 - 80.0));
        let stride = run.samples.len().div_ceil(1000).max(1);
        let trail = (0..run.samples.len()).step_by(stride).collect();
        Scene { run, view, desired, order: shape_order(run), trail }
    }

    fn draw(&self, svg: &mut String, idx: usize) -> Result<(), String> {
        let err = |e: DrawingAreaErrorKind<_>| format!("{e:?}");
        let root = SVGBackend::with_string(svg, FRAME_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let run = self.run;
        let sample = &run.samples[idx];
        let stretch = if (self.view.stretch - 1.0).abs() > 0.01 { " (axes not to scale)" } else { "" };
        let title = format!("{}   t = {:.2} s{stretch}", run.formation.name, sample.t);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(self.view.x.0..self.view.x.1, self.view.y.0..self.view.y.1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.12))
            .x_desc("x (m)")
            .y_desc("y (m)")
            .draw()
            .map_err(err)?;
        for (i, path) in self.desired.iter().enumerate() {
            chart
                .draw_series(LineSeries::new(path.iter().copied(), colour(i).mix(0.35).stroke_width(1)))
                .map_err(err)?;
        }
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let (kx, ky) =
            (pw as f64 / (self.view.x.1 - self.view.x.0), ph as f64 / (self.view.y.1 - self.view.y.0));
        for (i, r) in sample.robots.iter().enumerate() {
            let c = colour(i);
            // The trail: the run so far.
            let trail = self.trail.iter().take_while(|&&k| k < idx).chain(std::iter::once(&idx));
            let points = trail.map(|&k| (run.samples[k].robots[i].x, run.samples[k].robots[i].y));
            chart.draw_series(LineSeries::new(points, c.stroke_width(2))).map_err(err)?;
            // The desired position: the path at the robot's own parameter.
            let p = run.formation.robots[i].path.derivatives(r.s, 0)[0];
            chart.draw_series(std::iter::once(Circle::new((p.x, p.y), 4, c.stroke_width(1)))).map_err(err)?;
        }
        let polygon: Vec<(f64, f64)> =
            self.order.iter().map(|&i| (sample.robots[i].x, sample.robots[i].y)).collect();
        chart.draw_series(std::iter::once(PathElement::new(polygon, BLACK.stroke_width(1)))).map_err(err)?;
        draw_robots(&mut chart, &sample.robots, (kx, ky))?;
        root.present().map_err(err)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_evenly_spaced_and_bounded() {
        let times: Vec<f64> = (0..=3000).map(|k| k as f64 * 0.01).collect();
        let p = plan(&times, Timing { fps: 20, duration: 10.0 });
        assert_eq!(p.frames.len(), 200);
        assert_eq!((p.frames[0], *p.frames.last().unwrap()), (0, 3000));
        assert_eq!(p.delay, 5);
        assert_eq!(p.subsampled_from, None);
        let p = plan(&times, Timing { fps: 50, duration: 60.0 });
        assert_eq!((p.frames.len(), p.subsampled_from, p.delay), (MAX_FRAMES, Some(3000), 10));
    }

    #[test]
    fn the_palette_has_256_colours_and_the_robot_colours_exactly() {
        let p = palette();
        assert_eq!(p.len(), 256);
        assert_eq!(nearest(&p, [31, 119, 180]), 0);
        assert_eq!(p[nearest(&p, [255, 255, 255]) as usize], [255, 255, 255]);
    }
}
