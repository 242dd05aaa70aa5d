//! The kinematic closed loop with the continuous safety filter in its vector field:
//! at every evaluation the law's (12)/(18) command `(vᵢ⁰, ωᵢ⁰)` is filtered
//! ([`super::filter`]) and the unicycles (1) move with the filtered `(vᵢ, ωᵢ)`; ṡᵢ
//! (22) and ṡ₀ (20) are the law's, never changed.

use super::barrier::Timing;
use super::filter::{Input, SafetyError, SafetyFilter};
use super::{FilterStats, SafetySpec};
use crate::closed_loop::{pose, ClosedLoop, ROBOT_STATES};
use crate::errors::NumericalFailure;
use crate::formation::{Formation, Pose};
use crate::integrator::OdeSystem;
use crate::simulate::{Sample, SimulatedLoop};

/// [`ClosedLoop`] with the continuous safety filter. Where the filter does not act,
/// its vector field is the loop's, bit for bit. It has no structured Newton solver
/// (the filter couples the robots), so it runs explicitly.
#[derive(Debug)]
pub struct FilteredLoop<'a> {
    inner: ClosedLoop<'a>,
    filter: SafetyFilter,
    poses: Vec<Pose>,
    start: Vec<Pose>,
    nominal: Vec<Input>,
    applied: Vec<Input>,
}

impl<'a> FilteredLoop<'a> {
    /// The loop of `formation` filtered by `spec`, with the robots' own limits as
    /// constraints of the QP.
    pub fn new(formation: &'a Formation, spec: &SafetySpec) -> Result<Self, SafetyError> {
        let limits: Vec<_> = formation.robots.iter().map(|r| r.limits).collect();
        let names: Vec<&str> = formation.robots.iter().map(|r| r.name.as_str()).collect();
        let filter = SafetyFilter::new(spec, Timing::Continuous, &limits, &names)?;
        let n = formation.robots.len();
        Ok(FilteredLoop {
            inner: ClosedLoop::new(formation),
            filter,
            poses: vec![Pose { x: 0.0, y: 0.0, theta: 0.0 }; n],
            start: vec![Pose { x: 0.0, y: 0.0, theta: 0.0 }; n],
            nominal: vec![[0.0; 2]; n],
            applied: vec![[0.0; 2]; n],
        })
    }

    /// What the filter did so far.
    pub fn filter_stats(&self) -> &FilterStats {
        self.filter.stats()
    }

    /// The filter.
    pub fn filter(&self) -> &SafetyFilter {
        &self.filter
    }

    /// Filters the commands of the last evaluation at `y`.
    fn filter_at(&mut self, y: &[f64]) -> super::SafetySample {
        for (i, ev) in self.inner.robots().iter().enumerate() {
            self.poses[i] = pose(y, i);
            self.nominal[i] = [ev.command.v, ev.command.omega];
        }
        self.filter.apply(&self.poses, &self.nominal, &mut self.applied)
    }
}

impl OdeSystem for FilteredLoop<'_> {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        self.inner.rhs(t, y, dy)?;
        if self.filter_at(y).active == 0 {
            return Ok(());
        }
        for (i, (u, u0)) in self.applied.iter().zip(&self.nominal).enumerate() {
            if u != u0 {
                // (1) with the filtered input.
                let b = ROBOT_STATES * i;
                let (sn, cs) = y[b + 2].sin_cos();
                dy[b] = u[0] * cs;
                dy[b + 1] = u[0] * sn;
                dy[b + 2] = u[1];
            }
        }
        Ok(())
    }

    /// A step may end only in the safe set (every considered h ≥ 0; the exact filter
    /// only), and must not jump across a barrier between its stages ([`super::step`]).
    fn step_limit(&mut self, _t0: f64, y0: &[f64], _t1: f64, y1: &[f64]) -> Option<f64> {
        for i in 0..self.poses.len() {
            self.start[i] = pose(y0, i);
            self.poses[i] = pose(y1, i);
        }
        // The exact filter's solutions never leave the safe set, so an end outside it
        // is the integrator's error; a local filter's may, and must be let through.
        if self.filter.is_exact() && !self.filter.in_safe_set(&self.poses) {
            return Some(0.5);
        }
        super::step::limit(self.filter.spec(), &self.start, &self.poses)
    }
}

impl SimulatedLoop for FilteredLoop<'_> {
    fn initial_state(&self) -> Vec<f64> {
        self.inner.initial_state()
    }

    fn sample(&mut self, t: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure> {
        self.inner.sample(t, y, out)?;
        let safety = self.filter_at(y);
        for (r, (u, u0)) in out.robots.iter_mut().zip(self.applied.iter().zip(&self.nominal)) {
            (r.v, r.omega) = (u[0], u[1]);
            (r.v_cmd, r.omega_cmd) = (u0[0], u0[1]);
        }
        out.safety = Some(safety);
        Ok(())
    }
}

/// By reference, so a run leaves the filter's statistics with the caller.
impl OdeSystem for &mut FilteredLoop<'_> {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        FilteredLoop::rhs(self, t, y, dy)
    }
    fn step_limit(&mut self, t0: f64, y0: &[f64], t1: f64, y1: &[f64]) -> Option<f64> {
        FilteredLoop::step_limit(self, t0, y0, t1, y1)
    }
}

impl SimulatedLoop for &mut FilteredLoop<'_> {
    fn initial_state(&self) -> Vec<f64> {
        self.inner.initial_state()
    }

    fn sample(&mut self, t: f64, y: &[f64], out: &mut Sample) -> Result<(), NumericalFailure> {
        FilteredLoop::sample(self, t, y, out)
    }
}
