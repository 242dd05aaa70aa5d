//! Error types of formation-core.

use thiserror::Error;

/// A numerical failure during a run: the run could not continue (a failure of the
/// arithmetic, not of the input).
#[derive(Clone, Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum NumericalFailure {
    /// A quantity became NaN or infinite.
    #[error("non-finite {quantity} of robot `{robot}` at t = {t}")]
    NonFinite {
        /// The robot concerned (or `formation` for shared quantities).
        robot: String,
        /// The time of the failure.
        t: f64,
        /// Which quantity, in docs/theory.md's words (e.g. `x_e`, `ω̄_d`, `ṡ₀`).
        quantity: String,
    },
    /// The step size fell below what floating point can resolve.
    #[error("step size underflow at t = {t} (h = {h:e})")]
    StepUnderflow {
        /// The time reached.
        t: f64,
        /// The rejected step size.
        h: f64,
    },
    /// Too many steps.
    #[error("more than {max_steps} steps before t = {t}")]
    TooManySteps {
        /// The time reached.
        t: f64,
        /// The step budget.
        max_steps: usize,
    },
}

/// Errors of formation-core's constructors and runs.
#[derive(Clone, Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum CoreError {
    /// A setting out of its range.
    #[error("{name} must be {expected}, got {value}")]
    InvalidSetting {
        /// The setting's name.
        name: &'static str,
        /// What is allowed.
        expected: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A setting at a scale double precision cannot resolve (see
    /// [`crate::resolution`]).
    #[error("{name} = {value:e} is {relation} {limit:e}: {reason}")]
    Unresolvable {
        /// The setting's name.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// "below" or "above".
        relation: &'static str,
        /// The limit it crosses.
        limit: f64,
        /// Why the arithmetic cannot resolve it.
        reason: &'static str,
    },
    /// A setting that asks for more work than a documented cap.
    #[error("{what}: {count:.4e} exceeds the cap of {cap}")]
    TooMuchWork {
        /// What is counted, with the settings it comes from.
        what: &'static str,
        /// The count asked for (a float: it may exceed every integer type).
        count: f64,
        /// The cap.
        cap: u64,
    },
    /// A run start (t₀, y₀) that does not fit the loop.
    #[error("invalid run start: {what}")]
    InvalidStart {
        /// What is wrong with it.
        what: String,
    },
    /// A capability that is not built yet.
    #[error("not supported: {what}")]
    Unsupported {
        /// What was asked for.
        what: &'static str,
    },
    /// A run failed numerically.
    #[error(transparent)]
    Numerical(#[from] NumericalFailure),
}
