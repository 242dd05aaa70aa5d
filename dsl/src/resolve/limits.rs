//! The limits of the settings: every value a file gives must lie at a scale double
//! precision resolves, and ask for bounded work. Each check states the rule, the
//! value, the limit and why (`docs/language.md`, "Limits of the settings"); the
//! constants and their derivations are in [`formation_core::resolution`].

use formation_core::plant::{check_sampled_work, SampledControl};
use formation_core::projection::{ProjectionBounds, ProjectionError};
use formation_core::resolution::{
    MAX_EXACT_INTEGER, MAX_MAGNITUDE, MAX_OUTPUT_SAMPLES, MAX_VERIFY_SAMPLES, MIN_RELATIVE_TOLERANCE,
    MIN_SCALE, RESOLUTION,
};
use formation_core::scenario::MAX_SAFETY_SAMPLES;
use formation_core::simulate::output_count;
use formation_core::{CoreError, SimulationSettings, Weights};
use nalgebra::Matrix6;

use super::blocks::SyncDraft;
use super::robots::RobotDraft;
use super::Resolver;
use crate::ast::Span;
use crate::errors::ErrorKind;
use crate::print::number;

/// The named tolerances of `verify` that are relative (compared with a rounded
/// quantity of size 1 after scaling), so below `MIN_RELATIVE_TOLERANCE` they test
/// rounding, and at 1 or above they accept anything.
const RELATIVE_TOLERANCES: [&str; 3] = ["lyapunov", "regularity", "s_rate"];

/// The named tolerances `verify` knows (`formation_verify::Tolerances::NAMES`):
/// never taken for a typo of `samples`, `seed` or `s_range`.
pub(super) const TOLERANCE_NAMES: [&str; 6] =
    ["lyapunov", "regularity", "coincidence", "s_rate", "v_increase", "converged"];

/// `v` to six significant digits in scientific notation, trailing zeros dropped
/// (`6.9e-10`, not `6.900000000000001e-10`).
fn sci(v: f64) -> String {
    let rounded: f64 = format!("{v:.5e}").parse().unwrap_or(v);
    format!("{rounded:e}")
}

/// The message for a number above [`MAX_MAGNITUDE`].
pub(super) fn magnitude_message(v: f64) -> String {
    format!(
        "{} is above {} in magnitude, the largest a setting may have: the toolkit multiplies up to three \
         settings (V (14), Ξ, M̄⁻¹), which would overflow double precision",
        number(v),
        number(MAX_MAGNITUDE)
    )
}

/// Spans of the settings of `simulate { ... }` that limits point at.
#[derive(Default)]
pub(super) struct SimulateSpans {
    t_end: Option<Span>,
    output_step: Option<Span>,
    rtol: Option<Span>,
    sample_period: Option<Span>,
    delay: Option<Span>,
}

impl SimulateSpans {
    /// Records the span of `key`'s value.
    pub(super) fn record(&mut self, key: &str, span: Span) {
        let slot = match key {
            "t_end" => &mut self.t_end,
            "output_step" => &mut self.output_step,
            "rtol" => &mut self.rtol,
            "sample_period" => &mut self.sample_period,
            "delay" => &mut self.delay,
            _ => return,
        };
        *slot = Some(span);
    }
}

/// What the checks that need ω₀ read.
pub(super) struct SyncScales<'a, 'b> {
    pub sync: &'a SyncDraft,
    pub robots: &'a [RobotDraft<'b>],
    pub starts: &'a [f64],
    pub simulate: &'a SimulationSettings,
    /// (inf, sup) of ω₀ on the resolver's samples of [0, t_end].
    pub omega0: (f64, f64),
    pub omega0_span: Span,
    pub eps_span: Span,
}

impl Resolver {
    fn out_of_range(&mut self, span: Span, message: String) {
        self.error(ErrorKind::OutOfRange { message, span: span.into() });
    }

    /// A positive scale at least [`MIN_SCALE`].
    pub(super) fn scale(&mut self, key: &str, v: f64, span: Span) -> Option<f64> {
        if v >= MIN_SCALE {
            return Some(v);
        }
        self.out_of_range(
            span,
            format!(
                "{key} = {} is below {}, the smallest scale a setting may have: products of three such \
                 scales would leave the normal range of double precision",
                number(v),
                number(MIN_SCALE)
            ),
        );
        None
    }

    /// A positive number without the scale floor, for settings whose own rule is
    /// stricter and says why (`layer`, `output_step`).
    pub(super) fn positive_unscaled(&mut self, key: &str, e: &crate::ast::Expr) -> Option<f64> {
        let v = self.number(e)?;
        self.check(key, v, e.span, v > 0.0, "positive")
    }

    /// An integer at most 2⁵³, so the one written is the one used.
    pub(super) fn exact_integer(&mut self, key: &str, v: f64, span: Span) -> Option<f64> {
        if v <= MAX_EXACT_INTEGER {
            return Some(v);
        }
        self.out_of_range(
            span,
            format!(
                "{key} = {v} is above 2^53 = 9007199254740992: integers above it are not exact in double \
                 precision, so the value used would not be the one written"
            ),
        );
        None
    }

    /// κ ∈ [0, 1) with `1 − κ ≥ RESOLUTION`: 1 − κ is computed with an error of u,
    /// which must stay a small part of it ((21) uses (1 − κ1)(1 − κ3)).
    pub(super) fn below_one(&mut self, key: &str, v: f64, span: Span) -> Option<f64> {
        if 1.0 - v >= RESOLUTION {
            return Some(v);
        }
        self.out_of_range(
            span,
            format!(
                "{key} = {} leaves 1 − {key} = {} below 1e-8: 1 − {key} is computed with an error of \
                 1.1e-16, and the gain condition (21) divides by it",
                number(v),
                sci(1.0 - v)
            ),
        );
        None
    }

    /// Every nonzero weight at least `RESOLUTION` times the largest: a smaller one
    /// weighs a term below the rounding of the sum it enters in (20).
    pub(super) fn weight_ratio(&mut self, w: Weights, span: Span) -> Option<Weights> {
        let all = [("gx", w.gx), ("gy", w.gy), ("gtheta", w.gtheta)];
        let max = all.iter().map(|p| p.1).fold(0.0, f64::max);
        if let Some((name, v)) = all.iter().find(|(_, v)| *v > 0.0 && *v < RESOLUTION * max) {
            self.out_of_range(
                span,
                format!(
                    "the weight {name} = {} is below 1e-8 · the largest weight {} = {}: its term in the \
                     synchronisation law (20) is below the rounding of the others; write 0 to drop it",
                    number(*v),
                    number(max),
                    sci(RESOLUTION * max)
                ),
            );
            return None;
        }
        Some(w)
    }

    /// At most [`MAX_VERIFY_SAMPLES`] cases per sampled claim.
    pub(super) fn samples_cap(&mut self, n: u64, span: Span) -> Option<u64> {
        if n <= MAX_VERIFY_SAMPLES {
            return Some(n);
        }
        self.out_of_range(
            span,
            format!(
                "samples = {n} is above the cap of {MAX_VERIFY_SAMPLES} cases per sampled claim \
                 (at about a microsecond a case, more would run for hours)"
            ),
        );
        None
    }

    /// `verify { safety_samples }` at most [`MAX_SAFETY_SAMPLES`]: each is a whole
    /// filtered run.
    pub(super) fn safety_samples_cap(&mut self, n: u64, span: Span) -> Option<u64> {
        if n <= MAX_SAFETY_SAMPLES {
            return Some(n);
        }
        self.out_of_range(
            span,
            format!(
                "safety_samples = {n} is above the cap of {MAX_SAFETY_SAMPLES} random starts (each is a whole filtered simulation)"
            ),
        );
        None
    }

    /// A range `(lo, hi)` at least `RESOLUTION · max(|lo|, |hi|)` wide: bisection
    /// by branch and bound then has 2²⁶ representable points to split before rounding
    /// stops it.
    pub(super) fn range_resolution(&mut self, key: &str, r: (f64, f64), span: Span) -> Option<(f64, f64)> {
        let (lo, hi) = r;
        let min = RESOLUTION * lo.abs().max(hi.abs());
        if hi - lo >= min {
            return Some(r);
        }
        self.out_of_range(
            span,
            format!(
                "`{key}` = ({lo}, {hi}) is {:.3e} wide, below 1e-8 · max(|lo|, |hi|) = {min:.3e}: a range \
                 this narrow for its magnitude has too few double-precision points to be bisected",
                hi - lo
            ),
        );
        None
    }

    /// A named tolerance of `verify`: relative ones in `[MIN_RELATIVE_TOLERANCE, 1)`.
    pub(super) fn tolerance(&mut self, key: &str, v: f64, span: Span) -> Option<f64> {
        if !RELATIVE_TOLERANCES.contains(&key) || (MIN_RELATIVE_TOLERANCE..1.0).contains(&v) {
            return Some(v);
        }
        let why = if v < 1.0 {
            "the quantities it compares are rounded to about 10u = 1.1e-15 of their size, so a smaller \
             tolerance judges rounding errors"
        } else {
            "a relative tolerance of 1 or more accepts any value, so the claim would test nothing"
        };
        self.out_of_range(
            span,
            format!("the relative tolerance {key} = {} must be in [1e-14, 1): {why}", number(v)),
        );
        None
    }

    /// `simulate { ... }`: rtol in `[MIN_RELATIVE_TOLERANCE, 1)`, at most
    /// [`MAX_OUTPUT_SAMPLES`] output samples, bounded sampled-data work.
    pub(super) fn simulate_limits(
        &mut self,
        s: &mut SimulationSettings,
        sampled: Option<&SampledControl>,
        spans: &SimulateSpans,
    ) {
        if let Some(span) = spans.rtol {
            if s.rtol < MIN_RELATIVE_TOLERANCE {
                self.out_of_range(
                    span,
                    format!(
                        "rtol = {} is below 1e-14: a Runge–Kutta error estimate is rounded to about \
                         10u|y| = 1.1e-15|y|, so the step size would shrink until it underflows",
                        number(s.rtol)
                    ),
                );
            } else if s.rtol >= 1.0 {
                self.out_of_range(
                    span,
                    format!(
                        "rtol = {} must be below 1: a relative error of 100 % or more is no accuracy",
                        number(s.rtol)
                    ),
                );
            }
        }
        let count = output_count(s.t_end, s.output_step);
        if count > MAX_OUTPUT_SAMPLES as f64 {
            let span = spans.output_step.or(spans.t_end).unwrap_or_default();
            self.out_of_range(
                span,
                format!(
                    "t_end / output_step = {} / {} asks for {} output samples, above the cap of \
                     {MAX_OUTPUT_SAMPLES}: choose a larger output_step (at least {})",
                    number(s.t_end),
                    number(s.output_step),
                    sci(count),
                    // Rounded up, so that the advice is itself accepted.
                    sci(s.t_end / (MAX_OUTPUT_SAMPLES as f64 - 2.0) * (1.0 + 1e-5))
                ),
            );
            // The rest of the file still resolves with the default grid.
            s.output_step = SimulationSettings::default().output_step.max(s.t_end / 1000.0);
        }
        let Some(sc) = sampled else { return };
        let period = sc.period;
        if let Err(CoreError::TooMuchWork { what, count, cap }) = check_sampled_work(sc, s.t_end) {
            let delay = what.contains("delay");
            let span = if delay { spans.delay } else { spans.sample_period.or(spans.t_end) };
            let message = if delay {
                format!(
                    "delay / sample_period = {} / {} = {} periods, above the cap of {cap}: the \
                     measurements in flight are kept and scanned every period",
                    number(sc.delay),
                    number(period),
                    sci(count)
                )
            } else {
                format!(
                    "t_end / sample_period = {} / {} asks for {} controller updates, above the cap \
                     of {cap}: each update restarts the integrator",
                    number(s.t_end),
                    number(period),
                    sci(count)
                )
            };
            self.out_of_range(span.unwrap_or_default(), message);
        }
    }

    /// The projection bounds, through core's validating constructor; errors point at `span`.
    pub(super) fn projection_bounds(
        &mut self,
        what: &str,
        centre: f64,
        radius: f64,
        layer: f64,
        span: Span,
    ) -> Option<ProjectionBounds> {
        match ProjectionBounds::new(centre, radius, layer) {
            Ok(b) => Some(b),
            Err(ProjectionError::LayerTooThin { layer, min }) => {
                self.out_of_range(
                    span,
                    format!(
                        "the layer for {what} = {} is below 1e-8·(µ_M + |c|) = 1e-8·({} + {}) = {}: the \
                         projection's Ξ cannot be resolved in double precision",
                        number(layer),
                        number(radius),
                        number(centre.abs()),
                        sci(min)
                    ),
                );
                None
            }
            Err(e) => {
                self.out_of_range(span, format!("the projection bounds for {what}: {e}"));
                None
            }
        }
    }

    /// Γ with `λ_min ≥ RESOLUTION · λ_max`: the adaptation (35) and V₂ (33) use Γ and
    /// Γ⁻¹, which lose log₁₀ κ(Γ) digits; κ ≤ 1e8 keeps eight.
    pub(super) fn gain_condition(&mut self, m: &Matrix6<f64>, span: Span) -> Option<()> {
        let ev = m.symmetric_eigen().eigenvalues;
        let max = ev.max();
        let min = ev.min();
        if min >= RESOLUTION * max {
            return Some(());
        }
        self.out_of_range(
            span,
            format!(
                "the adaptation gain's condition number λ_max/λ_min = {}/{} = {} is above 1e8: Γ⁻¹ in V₂ \
                 (33) would lose more than 8 of the 16 digits of double precision",
                sci(max),
                sci(min),
                sci(max / min)
            ),
        );
        None
    }

    /// `M̄ = diag(M̄11, M̄22)` with `M̄11 b²/M̄22` in `[1e-8, 1e8]`: the wheel torques
    /// (34) add the force row and the torque row / b through B̄⁻¹, and a row below 1e-8
    /// of the other is only rounding in the sum.
    pub(super) fn inertia_ratio(&mut self, who: &str, m11: f64, m22: f64, b: f64, span: Span) -> bool {
        let ratio = m11 * b * b / m22;
        if (RESOLUTION..=1.0 / RESOLUTION).contains(&ratio) {
            return true;
        }
        self.out_of_range(
            span,
            format!(
                "{who}: M̄11·b²/M̄22 = {}·{}²/{} = {} is outside [1e-8, 1e8]: the wheel torques (34) add \
                 the force and torque rows, and one below 1e-8 of the other is lost in rounding",
                number(m11),
                number(b),
                number(m22),
                sci(ratio)
            ),
        );
        false
    }

    /// The checks that need ω₀: ε_ω resolvable against ω₀ and every path parameter
    /// resolvable at the output step.
    pub(super) fn sync_limits(&mut self, x: &SyncScales<'_, '_>) {
        let (inf, sup) = x.omega0;
        if sup > MAX_MAGNITUDE || inf < MIN_SCALE {
            let v = if sup > MAX_MAGNITUDE { sup } else { inf };
            self.out_of_range(
                x.omega0_span,
                format!(
                    "omega0 reaches {} on [0, t_end], outside [1e-100, 1e100], the scales a setting may \
                     have: products of three such would leave double precision",
                    number(v)
                ),
            );
            return;
        }
        let eps = x.sync.eps_omega.map_or(0.0, |e| e.0);
        if eps < RESOLUTION * sup {
            self.out_of_range(
                x.eps_span,
                format!(
                    "eps_omega = {} is below 1e-8 · sup omega0 = {}: the synchronisation term of ṡᵢ (22) \
                     would be below the rounding of omega0",
                    number(eps),
                    sci(RESOLUTION * sup)
                ),
            );
        }
        // s advances by at least inf ω₀ · h per output step; at |s| above
        // 1e8 · inf ω₀ · h that advance is below 1e-8 |s|, i.e. fewer than 1e8 units
        // of rounding, and from about 1e16 · inf ω₀ · h on s + ṡh == s.
        let step = inf * x.simulate.output_step;
        let travel = (sup + eps) * x.simulate.t_end;
        let limit = step / RESOLUTION;
        for (d, &s) in x.robots.iter().zip(x.starts) {
            let reach = s.abs() + travel;
            if reach <= limit {
                continue;
            }
            let span = d.s_span.or(x.sync.s_start_span).unwrap_or(x.omega0_span);
            let name = d.name.as_ref().map_or("?", |n| n.name.as_str());
            self.out_of_range(
                span,
                format!(
                    "robot `{name}`'s path parameter reaches |s| = {} + {} = {}, above \
                     1e8 · inf omega0 · output_step = {}: one output step advances s by {}, \
                     below 1e-8 of |s|, which double precision cannot resolve",
                    number(s.abs()),
                    number(travel),
                    sci(reach),
                    sci(limit),
                    sci(step)
                ),
            );
            return;
        }
    }
}
