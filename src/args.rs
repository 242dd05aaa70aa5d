//! Raw command-line arguments (clap). They become a validated [`crate::config`]
//! before any work starts.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

/// Formation path following for unicycle robots: simulate and verify.
#[derive(Debug, Parser)]
#[command(name = "formation", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// The flags every subcommand takes.
    #[command(flatten)]
    pub global: GlobalArgs,
}

/// Flags accepted before or after the subcommand.
#[derive(Debug, clap::Args)]
pub struct GlobalArgs {
    /// Colour in diagnostics: `auto` (when standard error is a terminal, unless
    /// NO_COLOR is set; CLICOLOR_FORCE forces it), `always` or `never`.
    #[arg(long, value_enum, global = true, default_value_t = ColorChoice::Auto)]
    pub color: ColorChoice,
    /// No summary and no progress line (diagnostics and output documents stay).
    #[arg(long, short, global = true)]
    pub quiet: bool,
    /// How diagnostics are written on standard error: `human` (with the source line)
    /// or `json` (one object per line; schema: verify/schema/diagnostic.schema.json).
    #[arg(long, value_enum, global = true, default_value_t = MessageFormat::Human)]
    pub message_format: MessageFormat,
}

/// When to colour diagnostics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ColorChoice {
    /// Colour on a terminal; NO_COLOR turns it off, CLICOLOR_FORCE on.
    Auto,
    /// Always colour.
    Always,
    /// Never colour.
    Never,
}

/// How diagnostics are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum MessageFormat {
    /// Rendered with the source line and a caret.
    Human,
    /// One JSON object per line.
    Json,
}

/// Shells that `formation completions` writes a script for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Shell {
    /// Bash.
    Bash,
    /// Zsh.
    Zsh,
    /// Fish.
    Fish,
    /// PowerShell.
    Powershell,
    /// Elvish.
    Elvish,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Parse and validate a .formation file; print a short summary or the diagnostics.
    Check {
        /// The .formation file.
        file: PathBuf,
        /// Also print each robot's ξ' and ξ'' in readable form.
        #[arg(long)]
        show_derivatives: bool,
        /// Diagnostics as JSON lines on standard error (as `--message-format json`)
        /// and a summary object on standard output.
        #[arg(long)]
        json: bool,
    },
    /// Simulate the closed loop and write the trajectory.
    Simulate {
        /// The .formation file.
        file: PathBuf,
        /// Where to write the trajectory (default: standard output).
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Output format (default: from the extension of `--out`, `.csv` or `.json`;
        /// CSV on standard output).
        #[arg(long, value_enum)]
        format: Option<Format>,
        /// Final time, overriding `simulate { t_end }`.
        #[arg(long, allow_negative_numbers = true)]
        t_end: Option<f64>,
        /// Output step, overriding `simulate { output_step }`.
        #[arg(long, allow_negative_numbers = true)]
        output_step: Option<f64>,
        /// Relative tolerance, overriding `simulate { rtol }`.
        #[arg(long, allow_negative_numbers = true)]
        rtol: Option<f64>,
        /// Absolute tolerance, overriding `simulate { atol }`.
        #[arg(long, allow_negative_numbers = true)]
        atol: Option<f64>,
        /// CSV layout: `wide`, one row per output time with `NAME.x` columns per
        /// robot, or `long`, one row per time and robot with a `robot` column.
        #[arg(long, value_enum, default_value_t = Layout::Wide)]
        layout: Layout,
        /// Also write a JSON document describing the trajectory: the file and its
        /// SHA-256, the input and its SHA-256, the settings, the tool version and
        /// the unit of every column.
        #[arg(long, value_name = "PATH")]
        meta: Option<PathBuf>,
        /// Start at the counterexample of `--claim` in this `verify --json` report
        /// (its poses, sᵢ, s₀, and for dynamic files ν and Θ̂, at its time), on the
        /// ideal loop, and say what the claim predicts along the run.
        #[arg(long, value_name = "REPORT.json", requires = "claim")]
        from: Option<PathBuf>,
        /// The claim whose counterexample `--from` replays, e.g. `eq22.s_rate`.
        #[arg(long, value_name = "ID", requires = "from")]
        claim: Option<String>,
        /// Run without the file's `safety { ... }` filter (the law's own commands),
        /// to compare with the filtered run on the same file.
        #[arg(long)]
        no_safety: bool,
        /// Run once per value of a setting, e.g. `delay=0:0.3:0.01` (a range) or
        /// `k1=1,2,5` (a list), and report which values converge (instead of
        /// writing a trajectory). Several `--sweep`s form a grid, the first varying
        /// slowest. The points run in parallel on FORMATION_THREADS threads
        /// (default: every core), with the same output whatever the count.
        #[arg(long, value_name = "NAME=START:STOP:STEP|NAME=A,B,…")]
        sweep: Vec<formation_core::sweep::Sweep>,
        /// Sweeps: a point converged when every |x_e|, |y_e|, |θ_e| stays below this
        /// over the last 10 % of the run.
        #[arg(
            long,
            value_name = "ERROR",
            default_value_t = formation_core::sweep::CONVERGED,
            allow_negative_numbers = true,
            requires = "sweep"
        )]
        converged_below: f64,
    },
    /// Check every claim of the paper on the file's paths and gains.
    ///
    /// Exit status 0 if no `toolkit` claim is refuted or inconclusive, 1 otherwise,
    /// 2 on an input error, 3 on a numerical failure. The claims, side by side, and
    /// their samples run on FORMATION_THREADS threads (a positive integer; default:
    /// every core), with the same report whatever the count.
    Verify {
        /// The .formation file.
        file: PathBuf,
        /// Write the report as JSON (schema: verify/schema/report.schema.json); implied
        /// by an `--out` ending in `.json`.
        #[arg(long)]
        json: bool,
        /// Random cases per sampled claim (a positive integer), overriding `verify { samples }`.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        samples: Option<u64>,
        /// Seed of the random cases, overriding `verify { seed }`.
        #[arg(long)]
        seed: Option<u64>,
        /// Check only these claims (comma-separated ids).
        #[arg(long, value_delimiter = ',')]
        only: Option<Vec<String>>,
        /// Also compute the margins of `cert.sampled`: the largest delay D* and sample
        /// period T* such that S is proved on every D in [0, D*] (at the file's T) and
        /// every T in [T_file, T*] (at the file's D).
        #[arg(long)]
        margins: bool,
        /// Where to write the report (default: standard output): `.json` for JSON,
        /// `.txt` for the readable report.
        #[arg(long, short)]
        out: Option<PathBuf>,
    },
    /// Search gains for the largest certified local rate (certificates G and U; on a
    /// sampled file, S's rate at its sample period and delay).
    ///
    /// Exit status 0 when gains are found, 1 when the limits are infeasible, 2 on an
    /// input error.
    Tune {
        /// The .formation file.
        file: PathBuf,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
        /// Write a copy of the file with only the gain values replaced.
        #[arg(long)]
        write: Option<PathBuf>,
    },
    /// Simulate and draw figures like the paper's Fig. 4 (SVG and PNG).
    Plot {
        /// The .formation file.
        file: PathBuf,
        /// The directory to write the figures into (created if missing).
        #[arg(long, short)]
        out: PathBuf,
        /// Image formats, comma-separated.
        #[arg(long, value_enum, value_delimiter = ',', default_values_t = [PlotFormat::Svg, PlotFormat::Png])]
        format: Vec<PlotFormat>,
        /// Final time, overriding `simulate { t_end }`.
        #[arg(long, allow_negative_numbers = true)]
        t_end: Option<f64>,
        /// Draw the run without the file's `safety { ... }` filter.
        #[arg(long)]
        no_safety: bool,
        /// Also write `DIR/STEM-animation.gif`: the robots moving along their
        /// trajectories, with trails, desired positions and the formation polygon.
        #[arg(long)]
        animate: bool,
        /// Frames per second of the animation, 1 to 100 (default 20).
        #[arg(long, allow_negative_numbers = true)]
        fps: Option<i64>,
        /// Length of the animation in seconds (default: the run compressed to 10 s);
        /// at most 600 frames, a longer one is subsampled.
        #[arg(long, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// Size of each single panel in pixels at 96 dpi, `WxH` (default 900x450);
        /// the overview is twice as wide and high.
        #[arg(long, value_name = "WxH")]
        size: Option<String>,
        /// Pixels per inch of the PNG files (default 96; the SVG is unchanged).
        #[arg(long, allow_negative_numbers = true)]
        dpi: Option<f64>,
        /// Size of legend text in pixels at 96 dpi (default 14; ticks, captions and
        /// titles follow it).
        #[arg(long, allow_negative_numbers = true)]
        font_size: Option<f64>,
    },
    /// Write a shell completion script on standard output.
    ///
    /// E.g. `formation completions bash > ~/.local/share/bash-completion/completions/formation`.
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: Shell,
    },
    /// Write the manual page (roff) on standard output, e.g. `formation man | man -l -`.
    Man,
}

/// Figure formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PlotFormat {
    /// Scalable vector graphics.
    Svg,
    /// Portable network graphics.
    Png,
}

/// CSV layouts of a trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Layout {
    /// One row per output time; per robot the columns `NAME.x, NAME.y, …`.
    Wide,
    /// One row per output time and robot: `t, s0, s0_dot, V, robot, x, y, …`.
    Long,
}

/// Trajectory output formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// Comma-separated values with a header row.
    Csv,
    /// One JSON document.
    Json,
}
