//! Adaptive, error-controlled integration with dense output on a fixed grid.
//!
//! - [`dopri`]: Dormand–Prince 5(4), explicit ([`Dopri5`]);
//! - [`radau`]: Radau IIA of order 5, implicit and L-stable ([`Radau5`]);
//! - [`tableau`]: both methods' coefficients as data, with their order conditions;
//! - [`stiffness`]: Hairer's stiffness test, which `method = auto` runs on the first
//!   Dormand–Prince steps;
//! - [`newton`]: the linear algebra of Radau IIA's Newton iteration ([`NewtonSolver`]):
//!   a dense reference and the O(N) block-diagonal-plus-rank-two solver of the
//!   kinematic loop's Jacobian;
//! - [`aggregate`]: the O(N) solver of blocks coupled through a few shared values
//!   (the dynamic loop's Jacobian);
//! - [`test_models`]: ODEs with closed-form solutions, which the tests run over both
//!   integrators.
//!
//! This module holds what the two methods share: the problem ([`OdeSystem`]), the
//! [`Tolerances`], the counters ([`StepStats`]), the step-budget and step-underflow
//! checks, the delivery of dense output on the output grid, and the [`StepMonitor`]
//! through which a caller watches and cancels a run ([`crate::cancel`]).
//!
//! Why our own and not diffsol: the product needs (a) no allocation per step, so
//! that the cost per robot-step stays flat up to 10,000 robots, (b) a numerical
//! failure that names the robot, the time and the quantity, which only the
//! right-hand side knows, and (c) output exactly on a fixed grid ending at `t_end`.
//! Dormand–Prince is also the reference the performance goals are stated against.

use std::iter::Peekable;

use crate::cancel::{Cancelled, RunControl};
use crate::errors::NumericalFailure;

pub mod aggregate;
pub mod dopri;
pub mod newton;
pub mod radau;
mod small_lu;
pub mod stiffness;
pub mod tableau;
pub mod test_models;

#[cfg(test)]
mod tests;

pub use aggregate::{BlockAggregateJacobian, BlockAggregateNewton, BlockAggregateSystem};
pub use dopri::{Dopri5, WatchedRun};
pub use newton::{BlockRankTwoJacobian, BlockRankTwoNewton, BlockRankTwoSystem, DenseNewton, NewtonSolver};
pub use radau::{ImplicitStats, Radau5};
pub use stiffness::{StiffnessProbe, StiffnessWatch, STIFF_H_LAMBDA, STIFF_STEPS};

/// An ODE `dy/dt = f(t, y)` whose evaluation can fail with a named fault.
pub trait OdeSystem {
    /// Writes `f(t, y)` into `dy`.
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure>;

    /// Whether the step from `(t0, y0)` to `(t1, y1)` may be accepted: `None` if so,
    /// else the factor in (0, 1) to shrink it by; Dormand–Prince rejects such a step
    /// whatever its error estimate. A system whose exact solutions stay in a set says
    /// so here, so that a long step cannot jump across the set's complement between
    /// its stages (the safety filter's safe set). Default: every step.
    fn step_limit(&mut self, _t0: f64, _y0: &[f64], _t1: f64, _y1: &[f64]) -> Option<f64> {
        None
    }
}

/// Is step `h` at time `t` too small to go on, over an integration of length `span`?
/// Below 10 ulp of t the time no longer advances; below 1e-12 of the span the run
/// would need more than 10¹² steps — a path that blows up, not a hard problem.
#[inline]
pub fn step_too_small(h: f64, t: f64, span: f64) -> bool {
    h.abs() <= (10.0 * f64::EPSILON * t.abs()).max(1e-12 * span.abs()).max(f64::MIN_POSITIVE)
}

/// The checks before every attempted step, common to both methods: the step budget
/// of `tol`, then [`step_too_small`].
#[inline]
pub(crate) fn check_step(
    stats: &StepStats,
    tol: &Tolerances,
    t: f64,
    h: f64,
    span: f64,
) -> Result<(), NumericalFailure> {
    if stats.accepted + stats.rejected >= tol.max_steps as u64 {
        return Err(NumericalFailure::TooManySteps { t, max_steps: tol.max_steps });
    }
    if step_too_small(h, t, span) {
        return Err(NumericalFailure::StepUnderflow { t, h });
    }
    Ok(())
}

/// Tolerances and limits of one integration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Largest step (default: the whole interval).
    pub h_max: f64,
    /// Step budget.
    pub max_steps: usize,
}

impl Tolerances {
    /// `rtol`, `atol` with no step-size cap and a budget of ten million steps.
    pub fn new(rtol: f64, atol: f64) -> Self {
        Tolerances { rtol, atol, h_max: f64::INFINITY, max_steps: 10_000_000 }
    }
}

/// Counters of one integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct StepStats {
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: u64,
}

/// What an integration tells its caller between steps, and the caller's say in
/// whether it goes on. Neither call touches the numbers: a monitored run computes
/// exactly what an unmonitored one does.
pub trait StepMonitor<E> {
    /// Before every attempted step (accepted or rejected) from time `t`; an error
    /// stops the run with it.
    fn before_step(&mut self, t: f64) -> Result<(), E>;
    /// After every accepted step, at its end `t` (outputs up to `t` delivered).
    fn after_accepted(&mut self, t: f64);
}

/// The monitor of a run nobody watches.
#[derive(Clone, Copy, Debug, Default)]
pub struct Unmonitored;

impl<E> StepMonitor<E> for Unmonitored {
    #[inline]
    fn before_step(&mut self, _t: f64) -> Result<(), E> {
        Ok(())
    }
    #[inline]
    fn after_accepted(&mut self, _t: f64) {}
}

/// A [`RunControl`]'s cancel flag is checked before every step, its progress
/// callback called after every accepted one.
impl<E: From<Cancelled>> StepMonitor<E> for RunControl<'_> {
    #[inline]
    fn before_step(&mut self, t: f64) -> Result<(), E> {
        Ok(self.check(t)?)
    }
    #[inline]
    fn after_accepted(&mut self, t: f64) {
        self.report(t);
    }
}

/// Hands `on_output` every output time at or before `t0` with the initial state
/// (they need no step).
pub(crate) fn deliver_initial<S, E, I: Iterator<Item = f64>>(
    sys: &mut S,
    outputs: &mut Peekable<I>,
    t0: f64,
    y0: &[f64],
    on_output: &mut impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
) -> Result<(), E> {
    while let Some(&to) = outputs.peek() {
        if to > t0 {
            break;
        }
        on_output(sys, to, y0)?;
        outputs.next();
    }
    Ok(())
}

/// Dense output of one accepted step ending at `t_new`: every output time up to
/// `t_new` receives the method's continuous extension, written into `dense` by
/// `interpolate(to, dense)` — except an output at or past `t_end`, which receives
/// the step's end point `y_end` at exactly `t_end` (the grid ends there exactly).
#[allow(clippy::too_many_arguments)] // the step's end, the grid and the interpolant, spelled out
pub(crate) fn deliver_step<S, E, I: Iterator<Item = f64>>(
    sys: &mut S,
    outputs: &mut Peekable<I>,
    t_new: f64,
    t_end: f64,
    y_end: &[f64],
    dense: &mut [f64],
    mut interpolate: impl FnMut(f64, &mut [f64]),
    on_output: &mut impl FnMut(&mut S, f64, &[f64]) -> Result<(), E>,
) -> Result<(), E> {
    while let Some(&to) = outputs.peek() {
        if to > t_new {
            break;
        }
        if to >= t_end {
            on_output(sys, t_end, y_end)?;
        } else {
            interpolate(to, dense);
            on_output(sys, to, dense)?;
        }
        outputs.next();
    }
    Ok(())
}
