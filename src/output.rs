//! Trajectory writers (CSV, JSON) and output files that are never half-written: data
//! goes to a temporary file beside the target, renamed into place when complete.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Mutex};

use formation_core::simulate::Sample;
use serde::Serialize;

use crate::decimal::push_f64;

/// The temporary files of uncommitted [`Output`]s. A command stopped by a signal
/// drops its outputs, but the fallback exit (a second signal, or no stop within the
/// grace time, `crate::interrupt`) ends the process without running `Drop`, so it
/// removes these ([`remove_temporary_files`]).
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Stops tracking `tmp` (committed or removed).
fn forget(tmp: &Path) {
    pending().retain(|p| p != tmp);
}

/// Removes every temporary file not yet committed; called when a signal ends the program.
pub fn remove_temporary_files() {
    for tmp in pending().drain(..) {
        let _ = std::fs::remove_file(tmp);
    }
}

/// Standard output, or a file written atomically.
pub struct Output {
    target: Option<(PathBuf, PathBuf)>,
    writer: BufWriter<Box<dyn Write>>,
    committed: bool,
}

impl Output {
    /// Opens the destination now, so an unwritable path fails before any work.
    pub fn create(path: Option<&Path>) -> io::Result<Output> {
        let Some(path) = path else {
            return Ok(Output {
                target: None,
                writer: BufWriter::new(Box::new(io::stdout().lock())),
                committed: false,
            });
        };
        if path.is_dir() {
            return Err(io::Error::new(io::ErrorKind::IsADirectory, "is a directory"));
        }
        // Special files (e.g. /dev/null) cannot be renamed over: write them directly.
        if path.exists() && !path.is_file() {
            let file = File::options().write(true).open(path)?;
            return Ok(Output { target: None, writer: BufWriter::new(Box::new(file)), committed: false });
        }
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
        // Tracked before it exists, so a signal at any point after creation removes it.
        pending().push(tmp.clone());
        let file = File::create(&tmp).inspect_err(|_| forget(&tmp))?;
        Ok(Output {
            target: Some((tmp, path.to_path_buf())),
            writer: BufWriter::with_capacity(1 << 16, Box::new(file)),
            committed: false,
        })
    }

    /// The writer.
    pub fn writer(&mut self) -> &mut impl Write {
        &mut self.writer
    }

    /// Flushes and moves the file into place.
    pub fn commit(mut self) -> io::Result<()> {
        self.writer.flush()?;
        if let Some((tmp, path)) = &self.target {
            std::fs::rename(tmp, path)?;
            forget(tmp);
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Output {
    fn drop(&mut self) {
        if !self.committed {
            if let Some((tmp, _)) = &self.target {
                let _ = std::fs::remove_file(tmp);
                forget(tmp);
            }
        }
    }
}

pub use crate::layout::{row_values, Columns, Shape};

/// Writes the CSV header of [`crate::layout::header_names`].
pub fn write_csv_header(
    w: &mut impl Write,
    robots: &[String],
    columns: Columns,
    shape: &Shape,
) -> io::Result<()> {
    let names = crate::layout::header_names(robots, columns, matches!(shape, Shape::Long(_)));
    writeln!(w, "{}", names.join(","))
}

/// Formats rows of `width` values each: the shortest round-trip decimal of every
/// value, exactly as `Display` prints it, comma-separated, one row per line
/// ([`Shape::Wide`]), or one line per robot of each row ([`Shape::Long`]: the global
/// values, the robot's name, its values).
pub fn push_csv_rows(out: &mut Vec<u8>, values: &[f64], width: usize, shape: &Shape) {
    fn push_list(out: &mut Vec<u8>, values: impl Iterator<Item = f64>) {
        for (k, x) in values.enumerate() {
            if k > 0 {
                out.push(b',');
            }
            push_f64(out, x);
        }
    }
    for row in values.chunks(width.max(1)) {
        match shape {
            Shape::Wide => {
                push_list(out, row.iter().copied());
                out.push(b'\n');
            }
            Shape::Long(long) => {
                for (name, idx) in &long.robots {
                    push_list(out, long.global.iter().map(|&k| row[k]));
                    out.push(b',');
                    out.extend_from_slice(name.as_bytes());
                    for &k in idx {
                        out.push(b',');
                        push_f64(out, row[k]);
                    }
                    out.push(b'\n');
                }
            }
        }
    }
}

/// CSV rows, formatted on other threads while the simulation runs.
///
/// Formatting the decimals costs about as much as integrating (Fig. 4: 3001 × 30
/// values), so the samples' values go in blocks, round robin, to
/// [`CsvRows::FORMATTERS`] formatter thread(s), and the formatted blocks come back to
/// be written here in block order — the writer (standard output's lock, a file)
/// never leaves this thread.
pub struct CsvRows {
    columns: Columns,
    shape: Shape,
    width: Option<usize>,
    block: Vec<f64>,
    formatters: Vec<Formatter>,
    /// Blocks handed out, and blocks written (in order: block k went to formatter k mod n).
    sent: usize,
    written: usize,
    /// A write failed: the block it held is gone, so nothing more is written or
    /// waited for (waiting would hang on a block already taken, issue 13).
    failed: bool,
}

/// One formatter thread and its two channels.
struct Formatter {
    blocks: Option<mpsc::SyncSender<(Vec<f64>, usize)>>,
    formatted: mpsc::Receiver<Vec<u8>>,
    thread: std::thread::JoinHandle<()>,
}

impl Formatter {
    fn spawn(shape: Shape) -> Option<Formatter> {
        let (blocks, todo) = mpsc::sync_channel::<(Vec<f64>, usize)>(8);
        let (done, formatted) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("csv".into())
            .spawn(move || {
                for (values, width) in todo {
                    // A decimal with its comma is mostly 18–25 bytes (Fig. 4: 20.5 on
                    // average): room for those, so the block is rarely moved as it grows
                    // (a copy of the block cost a fifth of this thread's time).
                    let mut out = Vec::with_capacity(26 * values.len() + 64);
                    push_csv_rows(&mut out, &values, width, &shape);
                    if done.send(out).is_err() {
                        return;
                    }
                }
            })
            .ok()?;
        Some(Formatter { blocks: Some(blocks), formatted, thread })
    }
}

impl CsvRows {
    /// Rows per block handed to a formatter, at most.
    const BLOCK_ROWS: usize = 128;
    /// Values per block, at most (but one row at least): with 10,000 robots a row is
    /// 100,004 values, and 128 of them (with their text, ≈ 20 bytes a value) would
    /// hold a whole 101-sample trajectory in memory (issue 16: 320 MB peak).
    const BLOCK_VALUES: usize = 1 << 16;

    /// Rows per block for rows of `width` values.
    fn block_rows(width: usize) -> usize {
        (Self::BLOCK_VALUES / width.max(1)).clamp(1, Self::BLOCK_ROWS)
    }
    /// Formatter threads. One: on 2 cores a second one cost CPU and gained no time
    /// (Fig. 4: 5.7 ms either way, docs/performance.md).
    pub const FORMATTERS: usize = 1;

    /// A writer of rows with `columns`; starts the formatter threads (none if
    /// threads cannot be started: then rows are formatted here).
    pub fn new(columns: Columns, shape: Shape) -> Self {
        let formatters: Vec<Formatter> =
            (0..Self::FORMATTERS).map_while(|_| Formatter::spawn(shape.clone())).collect();
        CsvRows {
            columns,
            shape,
            width: None,
            block: Vec::new(),
            formatters,
            sent: 0,
            written: 0,
            failed: false,
        }
    }

    /// The layout the rows are written in.
    pub fn shape(&self) -> &Shape {
        &self.shape
    }

    /// Adds one sample; hands a full block to a formatter and writes the blocks
    /// already formatted, in order.
    pub fn push(&mut self, w: &mut impl Write, s: &Sample) -> io::Result<()> {
        if self.failed {
            return Err(io::Error::other("an earlier write failed"));
        }
        let before = self.block.len();
        row_values(&mut self.block, s, self.columns);
        let width = *self.width.get_or_insert(self.block.len() - before);
        if self.block.len() >= Self::block_rows(width) * width {
            self.send(w)?;
            self.write_formatted(w, false)?;
        }
        Ok(())
    }

    /// Writes the formatted blocks in order: those ready, or (`wait`) all handed out.
    fn write_formatted(&mut self, w: &mut impl Write, wait: bool) -> io::Result<()> {
        while self.written < self.sent {
            let f = &self.formatters[self.written % self.formatters.len()];
            let out = if wait {
                f.formatted.recv().map_err(|_| io::Error::other("a CSV formatter thread stopped"))?
            } else {
                match f.formatted.try_recv() {
                    Ok(out) => out,
                    Err(_) => break,
                }
            };
            // The block is ours now: whatever the write does, it counts as written.
            self.written += 1;
            if let Err(e) = w.write_all(&out) {
                self.failed = true;
                return Err(e);
            }
        }
        Ok(())
    }

    fn send(&mut self, w: &mut impl Write) -> io::Result<()> {
        let width = self.width.unwrap_or(1);
        let block = std::mem::take(&mut self.block);
        let n = self.formatters.len();
        let sent = match self.formatters.get(self.sent % n.max(1)).and_then(|f| f.blocks.as_ref()) {
            Some(tx) => tx.send((block, width)).map_err(|mpsc::SendError((block, _))| block),
            None => Err(block),
        };
        match sent {
            Ok(()) => self.sent += 1,
            Err(block) => {
                // No formatter (none started, or one panicked): write what is
                // pending, in order, then format here from now on.
                self.drain(w)?;
                self.formatters.clear();
                let mut out = Vec::new();
                push_csv_rows(&mut out, &block, width, &self.shape);
                if let Err(e) = w.write_all(&out) {
                    self.failed = true;
                    return Err(e);
                }
            }
        }
        Ok(())
    }

    /// Waits for every block handed out and writes them in order.
    fn drain(&mut self, w: &mut impl Write) -> io::Result<()> {
        self.write_formatted(w, true)?;
        self.sent = 0;
        self.written = 0;
        Ok(())
    }

    /// Formats and writes everything left, in order.
    /// After a failed write, writes nothing and returns at once (the formatters are
    /// stopped, not waited for).
    pub fn finish(mut self, w: &mut impl Write) -> io::Result<()> {
        let drained = if self.failed {
            Err(io::Error::other("an earlier write failed"))
        } else if self.block.is_empty() {
            self.drain(w)
        } else {
            self.send(w).and_then(|()| self.drain(w))
        };
        // Closing the channels ends the formatters.
        for f in &mut self.formatters {
            f.blocks = None;
        }
        for f in self.formatters.drain(..) {
            let _ = f.thread.join();
        }
        drained
    }
}

/// Pairs listed in the human summary (all of them are in the JSON summary).
pub const CLOSEST_SHOWN: usize = 3;

/// Robots above this count skip the O(N²) pairwise distances.
pub const MAX_DISTANCE_ROBOTS: usize = 200;

/// The closest approach of every pair of robots over a run, and the times a
/// `safety_radius` was first violated.
pub struct Distances {
    n: usize,
    radius: Option<f64>,
    /// Per pair (i < j, row-major): (distance, time).
    min: Vec<(f64, f64)>,
    /// Per pair: the first time the distance fell below the safety radius.
    first_violation: Vec<Option<f64>>,
    /// The safety filter's columns over the run (filtered runs).
    safety: SafetyTracker,
}

/// The safety filter's activity over a run, from the samples' `safety` columns:
/// integrals by the trapezoidal rule on the output grid.
#[derive(Default)]
struct SafetyTracker {
    seen: bool,
    last: Option<(f64, f64, u8)>,
    active_time: f64,
    total_time: f64,
    intervention: f64,
    fallback_samples: u64,
    min_h: f64,
    min_d: (f64, f64),
}

impl SafetyTracker {
    fn record(&mut self, s: &Sample) {
        let Some(f) = s.safety else { return };
        if !self.seen {
            self.seen = true;
            self.min_h = f64::INFINITY;
            self.min_d = (f64::INFINITY, s.t);
        }
        if let Some((t, change, active)) = self.last {
            let dt = s.t - t;
            self.total_time += dt;
            self.active_time += 0.5 * dt * f64::from(active + f.active);
            self.intervention += 0.5 * dt * (change + f.change);
        }
        self.last = Some((s.t, f.change, f.active));
        self.fallback_samples += u64::from(f.fallback);
        self.min_h = self.min_h.min(f.h_min);
        if f.d_min < self.min_d.0 {
            self.min_d = (f.d_min, s.t);
        }
    }
}

/// What the safety filter did over a run.
#[derive(Serialize)]
pub struct SafetySummary {
    /// Fraction of the run's time the filter changed a command (trapezoidal rule on
    /// the samples' `safety.active`).
    pub active_fraction: f64,
    /// The intervention `∫ Σᵢ |uᵢ − uᵢ⁰|² dt` ((m/s)² s + (rad/s)² s), trapezoidal
    /// rule on the output grid.
    pub intervention: f64,
    /// Samples at which the fallback u = 0 was applied.
    pub fallback_samples: u64,
    /// Smallest `safety.h_min` over the samples.
    pub min_h: Option<f64>,
    /// Smallest `safety.d_min` over the samples (m), and when.
    pub min_d: Option<(f64, f64)>,
    /// The filter's own counters over every evaluation.
    pub filter: Option<formation_core::safety::FilterStats>,
}

/// One pair's closest approach.
#[derive(Serialize)]
pub struct PairDistance<'a> {
    /// First robot.
    pub a: &'a str,
    /// Second robot.
    pub b: &'a str,
    /// Smallest distance seen (m).
    pub distance: f64,
    /// When.
    pub t: f64,
    /// The first time it fell below `safety_radius`, if it did.
    pub violation_at: Option<f64>,
}

impl Distances {
    /// A tracker for `n` robots (inactive past [`MAX_DISTANCE_ROBOTS`]).
    pub fn new(n: usize, radius: Option<f64>) -> Self {
        let pairs = if n <= MAX_DISTANCE_ROBOTS { n * n.saturating_sub(1) / 2 } else { 0 };
        Distances {
            n,
            radius,
            min: vec![(f64::INFINITY, 0.0); pairs],
            first_violation: vec![None; pairs],
            safety: SafetyTracker::default(),
        }
    }

    /// The safety filter's activity, for a filtered run.
    fn safety_summary(&self, run: &formation_core::scenario::RunResult) -> Option<SafetySummary> {
        let t = &self.safety;
        (t.seen || run.safety.is_some()).then(|| SafetySummary {
            active_fraction: if t.total_time > 0.0 { t.active_time / t.total_time } else { 0.0 },
            intervention: t.intervention,
            fallback_samples: t.fallback_samples,
            min_h: t.min_h.is_finite().then_some(t.min_h),
            min_d: t.min_d.0.is_finite().then_some(t.min_d),
            filter: run.safety.clone(),
        })
    }

    /// Is it tracking (few enough robots)?
    pub fn active(&self) -> bool {
        self.n <= MAX_DISTANCE_ROBOTS
    }

    /// Updates with one sample.
    pub fn record(&mut self, s: &Sample) {
        self.safety.record(s);
        if !self.active() {
            return;
        }
        let mut k = 0;
        for i in 0..self.n {
            for j in i + 1..self.n {
                let (a, b) = (&s.robots[i], &s.robots[j]);
                let d = (a.x - b.x).hypot(a.y - b.y);
                if d < self.min[k].0 {
                    self.min[k] = (d, s.t);
                }
                if self.radius.is_some_and(|r| d < r) && self.first_violation[k].is_none() {
                    self.first_violation[k] = Some(s.t);
                }
                k += 1;
            }
        }
    }

    /// Every pair, closest first.
    pub fn pairs<'a>(&self, names: &'a [String]) -> Vec<PairDistance<'a>> {
        let mut out = Vec::with_capacity(self.min.len());
        let mut k = 0;
        for i in 0..self.n.min(names.len()) {
            for j in i + 1..self.n {
                if k < self.min.len() {
                    let (distance, t) = self.min[k];
                    out.push(PairDistance {
                        a: &names[i],
                        b: &names[j],
                        distance,
                        t,
                        violation_at: self.first_violation[k],
                    });
                }
                k += 1;
            }
        }
        out.sort_by(|p, q| p.distance.total_cmp(&q.distance));
        out
    }
}

/// The parts of the JSON document around the samples.
#[derive(Serialize)]
pub struct JsonHead<'a> {
    /// Formation name.
    pub formation: &'a str,
    /// Robot names, in file order (the order of `robots` in each sample).
    pub robots: &'a [String],
    /// Settings used.
    pub settings: &'a formation_core::SimulationSettings,
    /// The plant: saturation and sampled-data control, if any.
    pub plant: &'a formation_core::plant::PlantOptions,
}

/// Streams `{"formation": …, "robots": […], "settings": {…}, "samples": [ … ], "summary": {…}}`.
pub struct JsonWriter {
    first: bool,
    names: Vec<String>,
}

/// One sample as written to JSON: every per-robot record carries its `robot` name,
/// so `pandas.json_normalize(doc["samples"], "robots", ["t", "s0"])` needs no zip.
#[derive(Serialize)]
struct JsonSample<'a> {
    t: f64,
    s0: f64,
    s0_dot: f64,
    #[serde(rename = "V")]
    lyapunov: f64,
    #[serde(rename = "V2", skip_serializing_if = "Option::is_none")]
    lyapunov2: Option<f64>,
    robots: Vec<Named<'a, formation_core::simulate::RobotSample>>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    dynamic: Vec<Named<'a, formation_core::simulate::DynamicRobotSample>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    safety: Option<formation_core::safety::SafetySample>,
}

/// A per-robot record with its robot's name first.
#[derive(Serialize)]
struct Named<'a, T> {
    robot: &'a str,
    #[serde(flatten)]
    record: &'a T,
}

impl JsonWriter {
    /// Writes the head and opens the sample list.
    pub fn start(w: &mut impl Write, head: &JsonHead<'_>) -> io::Result<JsonWriter> {
        let text = serde_json::to_string(head).map_err(io::Error::other)?;
        // Reopen the head object to append the sample list.
        write!(w, "{},\"samples\":[", &text[..text.len() - 1])?;
        Ok(JsonWriter { first: true, names: head.robots.to_vec() })
    }

    /// Writes one sample.
    pub fn sample(&mut self, w: &mut impl Write, s: &Sample) -> io::Result<()> {
        if !self.first {
            w.write_all(b",")?;
        }
        self.first = false;
        let named = |k: usize| self.names.get(k).map_or("", String::as_str);
        let sample = JsonSample {
            t: s.t,
            s0: s.s0,
            s0_dot: s.s0_dot,
            lyapunov: s.lyapunov,
            lyapunov2: s.lyapunov2,
            robots: s
                .robots
                .iter()
                .enumerate()
                .map(|(k, record)| Named { robot: named(k), record })
                .collect(),
            dynamic: s
                .dynamic
                .iter()
                .enumerate()
                .map(|(k, record)| Named { robot: named(k), record })
                .collect(),
            safety: s.safety,
        };
        serde_json::to_writer(&mut *w, &sample).map_err(io::Error::from)
    }

    /// Closes the list and writes the summary.
    pub fn finish(self, w: &mut impl Write, summary: &impl Serialize) -> io::Result<()> {
        write!(w, "],\"summary\":")?;
        serde_json::to_writer(&mut *w, summary).map_err(io::Error::from)?;
        writeln!(w, "}}")
    }
}

/// The run summary written to JSON and printed on standard error.
#[derive(Serialize)]
pub struct Summary<'a> {
    /// Final time.
    pub t_end: f64,
    /// Final errors per robot.
    pub final_errors: Vec<FinalErrors<'a>>,
    /// `sqrt(Σ (sᵢ − s₀)²)` at t_end.
    pub final_sync_error: f64,
    /// The Lyapunov function watched: `V` (14), or `V2` (33) for dynamic files.
    pub lyapunov: &'static str,
    /// Largest increase of it between consecutive samples.
    pub max_v_increase: f64,
    /// Smallest ṡᵢ seen.
    pub min_s_dot: f64,
    /// The method that ran (`auto` resolved).
    pub method: formation_core::Method,
    /// When `auto` handed over from Dormand–Prince to Radau IIA (stiffness detected).
    pub switched_at: Option<f64>,
    /// Integrator counters (both methods, when `auto` switched) and sample count.
    pub steps: formation_core::integrator::StepStats,
    /// Radau IIA's Newton counters (Jacobians, factorisation pairs, iterations) when it
    /// ran; the Jacobians' right-hand sides are in `steps`.
    pub newton: Option<formation_core::integrator::ImplicitStats>,
    /// Samples written.
    pub samples: u64,
    /// Per robot, samples with a saturated input (saturation active only).
    pub saturated_samples: Option<Vec<SaturatedCount<'a>>>,
    /// Closest approach of every pair of robots, closest first (up to 200 robots).
    pub min_distances: Option<Vec<PairDistance<'a>>>,
    /// `limits { safety_radius }`, if set.
    pub safety_radius: Option<f64>,
    /// What the safety filter did, for a filtered run.
    pub safety: Option<SafetySummary>,
}

/// One robot's count of saturated samples.
#[derive(Serialize)]
pub struct SaturatedCount<'a> {
    /// Robot name.
    pub robot: &'a str,
    /// Samples at which v or ω (or a wheel torque) was clipped.
    pub samples: u64,
}

/// One robot's errors at t_end.
#[derive(Serialize)]
pub struct FinalErrors<'a> {
    /// Robot name.
    pub robot: &'a str,
    /// x_e.
    pub xe: f64,
    /// y_e.
    pub ye: f64,
    /// θ_e.
    pub thetae: f64,
}

impl<'a> Summary<'a> {
    /// The summary of a finished run.
    pub fn new(
        names: &'a [String],
        run: &formation_core::scenario::RunResult,
        distances: &Distances,
    ) -> Self {
        let stats = &run.stats;
        let last = &stats.last;
        Summary {
            t_end: last.t,
            final_errors: names
                .iter()
                .zip(&last.robots)
                .map(|(n, r)| FinalErrors { robot: n, xe: r.xe, ye: r.ye, thetae: r.thetae })
                .collect(),
            final_sync_error: last.sync_error(),
            lyapunov: if last.lyapunov2.is_some() { "V2" } else { "V" },
            max_v_increase: stats.max_v_increase,
            min_s_dot: stats.min_s_dot,
            method: stats.method,
            switched_at: stats.switched_at,
            steps: stats.steps,
            newton: (stats.method == formation_core::Method::Implicit).then_some(stats.implicit),
            samples: stats.samples,
            saturated_samples: run.saturated.as_ref().map(|c| {
                names.iter().zip(c).map(|(n, &samples)| SaturatedCount { robot: n, samples }).collect()
            }),
            min_distances: (distances.active() && names.len() > 1).then(|| distances.pairs(names)),
            safety_radius: distances.radius,
            safety: distances.safety_summary(run),
        }
    }

    /// Human-readable lines for standard error.
    pub fn render(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let width = self.final_errors.iter().map(|e| e.robot.len()).max().unwrap_or(5).max(5);
        let _ = writeln!(s, "final errors at t = {}:", self.t_end);
        let _ = writeln!(s, "  {:width$}  {:>12}  {:>12}  {:>12}", "robot", "x_e", "y_e", "θ_e");
        for e in &self.final_errors {
            let _ =
                writeln!(s, "  {:width$}  {:>12.4e}  {:>12.4e}  {:>12.4e}", e.robot, e.xe, e.ye, e.thetae);
        }
        let _ = writeln!(s, "path-parameter error sqrt(Σ(sᵢ − s₀)²) = {:.4e}", self.final_sync_error);
        let _ = writeln!(s, "max {} increase between samples = {:.3e}", self.lyapunov, self.max_v_increase);
        let _ = writeln!(s, "min ṡᵢ = {:.6}", self.min_s_dot);
        if let Some(sat) = &self.saturated_samples {
            let list: Vec<String> = sat.iter().map(|c| format!("{} {}", c.robot, c.samples)).collect();
            let _ = writeln!(s, "saturated samples per robot: {}", list.join(", "));
        }
        if let Some(pairs) = &self.min_distances {
            // Say how many of how many: the JSON summary has every pair.
            let shown = pairs.len().min(CLOSEST_SHOWN);
            if pairs.len() > shown {
                let _ = writeln!(
                    s,
                    "closest approaches: the {shown} closest of {} pairs (every pair in --format json)",
                    pairs.len()
                );
            }
            for p in pairs.iter().take(shown) {
                let _ = writeln!(
                    s,
                    "closest approach: `{}`–`{}` {:.4} m at t = {:.3}",
                    p.a, p.b, p.distance, p.t
                );
            }
            for p in pairs.iter().filter(|p| p.violation_at.is_some()) {
                let _ = writeln!(
                    s,
                    "SAFETY: `{}`–`{}` closer than safety_radius = {} from t = {:.3} (closest {:.4} m at t = {:.3})",
                    p.a,
                    p.b,
                    self.safety_radius.unwrap_or(0.0),
                    p.violation_at.unwrap_or(0.0),
                    p.distance,
                    p.t
                );
            }
        }
        if let Some(f) = &self.safety {
            let _ = write!(
                s,
                "safety filter: active {:.1} % of the time, intervention ∫Σ|u − u⁰|² dt = {:.4e}",
                100.0 * f.active_fraction,
                f.intervention
            );
            if let Some((d, t)) = f.min_d {
                let _ = write!(s, ", closest centres it saw {d:.4} m at t = {t:.3}");
            }
            let _ = writeln!(s);
            if let Some(st) = &f.filter {
                let _ = writeln!(
                    s,
                    "safety filter: {} evaluations, {} active, {} QP solves, {} fallbacks to u = 0 on the safe set, {} evaluations outside it (u = 0; trial states of rejected steps), {} rank-deficient solves",
                    st.evaluations, st.active, st.solves, st.fallbacks, st.outside_safe_set, st.rank_deficient
                );
            }
        }
        let _ = write!(
            s,
            "{} samples, {} steps ({} rejected), {} right-hand sides, method: {}",
            self.samples,
            self.steps.accepted,
            self.steps.rejected,
            self.steps.rhs_evaluations,
            match self.method {
                formation_core::Method::Implicit => "implicit (Radau IIA)",
                _ => "explicit (Dormand–Prince)",
            }
        );
        if let Some(t) = self.switched_at {
            let _ = write!(s, " from t = {t:.4} (Dormand–Prince before it, until stiffness was detected)");
        }
        if let Some(n) = &self.newton {
            let _ = write!(
                s,
                "; Newton: {} Jacobians (their right-hand sides counted above), {} factorisation pairs, {} iterations",
                n.jacobians, n.factorisations, n.newton_iterations
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::simulate::RobotSample;

    /// Accepts `budget` bytes, then fails every write with `kind`.
    struct Failing {
        budget: usize,
        kind: io::ErrorKind,
    }

    impl Write for Failing {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if self.budget == 0 {
                return Err(io::Error::from(self.kind));
            }
            let n = buf.len().min(self.budget);
            self.budget -= n;
            Ok(n)
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    fn sample(k: usize) -> Sample {
        Sample { t: k as f64 * 0.01, robots: vec![RobotSample::default(); 2], ..Sample::default() }
    }

    #[test]
    fn a_failed_write_ends_finish_at_once_with_the_error() {
        // Issue 13: after write_all failed on a block taken from a formatter, finish
        // waited for that block forever. Run it on a thread with a deadline.
        for budget in [0, 1, 5_000, 40_000] {
            let (tx, rx) = mpsc::channel();
            std::thread::spawn(move || {
                let mut w = Failing { budget, kind: io::ErrorKind::BrokenPipe };
                let mut rows = CsvRows::new(Columns::default(), Shape::Wide);
                let mut first_error = None;
                for k in 0..20_000 {
                    if let Err(e) = rows.push(&mut w, &sample(k)) {
                        first_error = Some(e.kind());
                        break;
                    }
                }
                let finished = rows.finish(&mut w).map_err(|e| e.kind());
                let _ = tx.send((first_error, finished));
            });
            let (first, finished) =
                rx.recv_timeout(std::time::Duration::from_secs(10)).expect("CsvRows::finish hung");
            assert_eq!(first, Some(io::ErrorKind::BrokenPipe), "budget {budget}");
            assert!(finished.is_err(), "budget {budget}: finish reports the failure");
        }
    }

    #[test]
    fn blocks_are_bounded_in_values_and_hold_at_least_one_row() {
        // Fig. 4 (34 values a row) keeps 128-row blocks; 10,000 robots one row each.
        assert_eq!(CsvRows::block_rows(34), CsvRows::BLOCK_ROWS);
        assert_eq!(CsvRows::block_rows(100_004), 1);
        assert_eq!(CsvRows::block_rows(1000), 65);
        assert_eq!(CsvRows::block_rows(0), CsvRows::BLOCK_ROWS);
        for width in [1, 33, 512, 5000, 70_000, 1 << 20] {
            let rows = CsvRows::block_rows(width);
            assert!(rows >= 1 && (rows == 1 || rows * width <= CsvRows::BLOCK_VALUES), "{width}");
        }
    }

    #[test]
    fn wide_rows_are_written_in_order_one_block_per_row() {
        let wide = |k: usize| Sample {
            t: k as f64,
            robots: vec![RobotSample { x: k as f64, ..RobotSample::default() }; 7000],
            ..Sample::default()
        };
        let mut out = Vec::new();
        let mut rows = CsvRows::new(Columns::default(), Shape::Wide);
        for k in 0..20 {
            rows.push(&mut out, &wide(k)).unwrap();
        }
        rows.finish(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 20);
        for (k, line) in lines.iter().enumerate() {
            assert_eq!(line.split(',').count(), 4 + 10 * 7000);
            assert_eq!(line.split(',').next(), Some(k.to_string().as_str()));
        }
    }

    #[test]
    fn without_failures_every_row_is_written_in_order() {
        let mut out = Vec::new();
        let mut rows = CsvRows::new(Columns::default(), Shape::Wide);
        for k in 0..1000 {
            rows.push(&mut out, &sample(k)).unwrap();
        }
        rows.finish(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let times: Vec<f64> = text.lines().map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
        assert_eq!(times.len(), 1000);
        assert!(times.windows(2).all(|w| w[0] < w[1]));
    }
}
