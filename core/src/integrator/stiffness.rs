//! Hairer's stiffness test on Dormand–Prince's accepted steps, which `method = auto`
//! runs on the first steps of a run to decide whether to hand over to Radau IIA.

use super::StepStats;

/// The `h|λ|` above which [`super::Dopri5::detect_stiffness`] counts a step as stability-limited.
pub const STIFF_H_LAMBDA: f64 = 1.5;
/// Stability-limited steps in a row that make [`super::Dopri5::detect_stiffness`] report stiffness.
pub const STIFF_STEPS: u32 = 10;

/// The outcome of [`super::Dopri5::detect_stiffness`].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StiffnessProbe {
    /// Whether the stiffness test fired.
    pub stiff: bool,
    /// How far the probe integrated.
    pub t: f64,
    /// The probe's counters.
    pub steps: StepStats,
    /// The largest `h|λ|` estimate seen on an accepted step.
    pub h_lambda: f64,
}

/// How [`super::Dopri5::integrate_watching`] watches for stiffness.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StiffnessWatch {
    /// Accepted steps watched (the test runs on these only).
    pub steps: u64,
    /// Stop when the watch ends, stiff or not (a probe); else integrate on to
    /// `t_end` unless the test fires. (A probe passes no output times.)
    pub stop_after: bool,
}

/// Hairer's stiffness test on successive accepted steps ([`super::Dopri5::detect_stiffness`]).
#[derive(Default)]
pub(crate) struct StiffnessTest {
    stiff_steps: u32,
    non_stiff_steps: u32,
}

impl StiffnessTest {
    /// Records one accepted step's `h|λ|`; true once [`STIFF_STEPS`] of them exceed
    /// [`STIFF_H_LAMBDA`] without 6 non-stiff ones in between.
    pub(crate) fn record(&mut self, h_lambda: f64) -> bool {
        if h_lambda > STIFF_H_LAMBDA {
            self.non_stiff_steps = 0;
            self.stiff_steps += 1;
        } else {
            self.non_stiff_steps += 1;
            if self.non_stiff_steps >= 6 {
                self.stiff_steps = 0;
            }
        }
        self.stiff_steps >= STIFF_STEPS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_test_fires_on_ten_stiff_steps_and_forgets_after_six_soft_ones() {
        let mut t = StiffnessTest::default();
        for _ in 0..9 {
            assert!(!t.record(2.5));
        }
        for _ in 0..5 {
            assert!(!t.record(0.5));
        }
        // Five soft steps do not reset the count: the tenth stiff one fires.
        assert!(t.record(2.5));
        let mut t = StiffnessTest::default();
        for _ in 0..9 {
            t.record(2.5);
        }
        for _ in 0..6 {
            t.record(0.5);
        }
        assert!(!t.record(2.5));
    }
}
