//! The scales double precision can resolve, shared by the language's checks of a
//! file's settings and by core's validating constructors (the table "Limits of the
//! settings" in `docs/language.md` states each rule).
//!
//! Every rule is of one of three kinds:
//! - a *magnitude window*: the toolkit multiplies up to three settings together and
//!   squares errors (V (14), Ξ of section 5, M̄⁻¹, the Lipschitz constant of
//!   projection (b)); with every magnitude in `[MIN_SCALE, MAX_MAGNITUDE]` such a
//!   product stays a normal double: `1e100³ = 1e300 < 1.8e308` and
//!   `1e-100³ = 1e-300 > 2.2e-308`;
//! - a *resolution* rule: a difference that decides a result must be at least
//!   [`RESOLUTION`] times the magnitudes it is computed from, so that its rounding
//!   error (a few units of [`UNIT_ROUNDOFF`] of those magnitudes) is at most
//!   `4u / 1e-8 ≈ 4.4e-8` of it;
//! - a *work cap*: counts of samples, restarts and points computed arithmetically
//!   (never by materialising them) and refused above a documented cap.

/// `u = 2⁻⁵³`, the unit roundoff of f64 (round to nearest).
pub const UNIT_ROUNDOFF: f64 = f64::EPSILON / 2.0;

/// The smallest ratio of a deciding difference to the magnitudes it is computed from.
/// `1e-8 ≈ √u`: a difference at this ratio still carries about 7 correct digits
/// after a rounding error of `4u` of the magnitudes (`4u / 1e-8 ≈ 4.4e-8`).
pub const RESOLUTION: f64 = 1e-8;

/// The largest magnitude of any number a file gives (coordinates, gains, model
/// parameters, times): products of three stay finite.
pub const MAX_MAGNITUDE: f64 = 1e100;

/// The smallest positive scale (gains, steps, tolerances, periods, widths, masses):
/// products of three stay normal (no subnormal loss of precision, no underflow to 0).
pub const MIN_SCALE: f64 = 1e-100;

/// The smallest relative tolerance an error test can meet: a Runge–Kutta error
/// estimate is a difference of stage sums whose rounding is about `10 u |y|`
/// (Dormand–Prince has 7 stages), so a relative tolerance below `≈ 100 u ≈ 1.1e-14`
/// asks the step size to shrink until it underflows.
pub const MIN_RELATIVE_TOLERANCE: f64 = 1e-14;

/// The most output samples one run may produce: 10⁷ samples are 2.4 GB of CSV for a
/// 10-robot formation (about 100 columns of ~24 bytes) and take minutes to write —
/// more than any plot or check needs; the grid is counted arithmetically
/// ([`crate::simulate::output_count`]) before any work.
pub const MAX_OUTPUT_SAMPLES: u64 = 10_000_000;

/// The most controller updates (`t_end / sample_period`) of a sampled-data run:
/// each restarts the integrator, so this bounds the restarts like
/// [`MAX_OUTPUT_SAMPLES`] bounds the samples.
pub const MAX_CONTROL_UPDATES: u64 = 10_000_000;

/// The most sampling periods one `delay` may span: the measurements in flight are
/// kept (a state vector each) and scanned every period, so `delay / sample_period`
/// bounds both memory and the work per period.
pub const MAX_DELAY_PERIODS: u64 = 100_000;

/// The most cases per sampled claim of `verify` (`samples`, `--samples`): a case
/// costs about a microsecond (a few evaluations of the vector field), so 10⁷ cases
/// are minutes per claim over the twenty-odd sampled claims — past that a run is
/// hours, which no CI can wait for.
pub const MAX_VERIFY_SAMPLES: u64 = 10_000_000;

/// The largest integer a file may give for a seed or a count: `2⁵³`, above which a
/// literal is rounded to a different integer than the one written.
pub const MAX_EXACT_INTEGER: f64 = 9_007_199_254_740_992.0;

/// Is `v` a finite magnitude at most [`MAX_MAGNITUDE`]?
pub fn within_magnitude(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_MAGNITUDE
}

/// Is `v` a positive scale in `[MIN_SCALE, MAX_MAGNITUDE]`?
pub fn within_scale(v: f64) -> bool {
    v.is_finite() && (MIN_SCALE..=MAX_MAGNITUDE).contains(&v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_of_three_stay_normal_and_finite() {
        let big = MAX_MAGNITUDE * MAX_MAGNITUDE * MAX_MAGNITUDE;
        assert!(big.is_finite());
        let small = MIN_SCALE * MIN_SCALE * MIN_SCALE;
        assert!(small.is_normal());
        // One step further and the product leaves the normal range.
        assert!(!(small * MIN_SCALE).is_normal());
    }

    #[test]
    fn max_exact_integer_is_two_to_the_53() {
        assert_eq!(MAX_EXACT_INTEGER, 2f64.powi(53));
        assert_eq!(MAX_EXACT_INTEGER + 1.0, MAX_EXACT_INTEGER);
    }

    #[test]
    fn windows() {
        assert!(within_scale(1.0) && within_scale(MIN_SCALE) && !within_scale(1e-101));
        assert!(!within_scale(0.0) && !within_scale(f64::NAN) && !within_scale(2e100));
        assert!(within_magnitude(-1e100) && !within_magnitude(1e101) && within_magnitude(0.0));
    }
}
