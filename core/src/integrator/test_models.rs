//! Reference ODEs with closed-form solutions (like diffsol's test models): the
//! problems the integrators are tested on, in one place, for any integrator — a
//! user's own included.

use super::OdeSystem;
use crate::errors::NumericalFailure;

/// An ODE with a known solution.
pub trait ReferenceProblem: OdeSystem {
    /// A short name for test messages.
    fn name(&self) -> &'static str;
    /// The initial state at t = 0.
    fn initial_state(&self) -> Vec<f64>;
    /// The end of the interval the problem is posed on.
    fn t_end(&self) -> f64;
    /// The exact solution at `t`.
    fn solution(&self, t: f64) -> Vec<f64>;
    /// Whether an explicit method needs steps set by stability rather than accuracy.
    fn stiff(&self) -> bool {
        false
    }
}

/// Exponential growth with a time-dependent rate: `y' = cos(t) y`, `y = exp(sin t)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Exponential {
    /// The end of the interval.
    pub t_end: f64,
}

impl OdeSystem for Exponential {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        dy[0] = t.cos() * y[0];
        Ok(())
    }
}

impl ReferenceProblem for Exponential {
    fn name(&self) -> &'static str {
        "exponential"
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![1.0]
    }
    fn t_end(&self) -> f64 {
        self.t_end
    }
    fn solution(&self, t: f64) -> Vec<f64> {
        vec![t.sin().exp()]
    }
}

/// The harmonic oscillator `y'' = −y` as a system: `y = (cos t, −sin t)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Oscillator {
    /// The end of the interval.
    pub t_end: f64,
}

impl OdeSystem for Oscillator {
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        dy[0] = y[1];
        dy[1] = -y[0];
        Ok(())
    }
}

impl ReferenceProblem for Oscillator {
    fn name(&self) -> &'static str {
        "oscillator"
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![1.0, 0.0]
    }
    fn t_end(&self) -> f64 {
        self.t_end
    }
    fn solution(&self, t: f64) -> Vec<f64> {
        vec![t.cos(), -t.sin()]
    }
}

/// A stiff linear system with eigenvalues −1 and −10⁴ (the diagonal system rotated
/// by 45°): from `(2, 0)`, `y = (e^{−t} + e^{−10⁴ t}, e^{−t} − e^{−10⁴ t})`.
#[derive(Clone, Copy, Debug, Default)]
pub struct StiffLinear {
    /// The end of the interval.
    pub t_end: f64,
}

impl StiffLinear {
    const SLOW: f64 = -1.0;
    const FAST: f64 = -1e4;
}

impl OdeSystem for StiffLinear {
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        let (a, b) = (Self::SLOW, Self::FAST);
        dy[0] = 0.5 * (a + b) * y[0] + 0.5 * (a - b) * y[1];
        dy[1] = 0.5 * (a - b) * y[0] + 0.5 * (a + b) * y[1];
        Ok(())
    }
}

impl ReferenceProblem for StiffLinear {
    fn name(&self) -> &'static str {
        "stiff linear"
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![2.0, 0.0]
    }
    fn t_end(&self) -> f64 {
        self.t_end
    }
    fn solution(&self, t: f64) -> Vec<f64> {
        let (f, s) = ((Self::SLOW * t).exp(), (Self::FAST * t).exp());
        vec![f + s, f - s]
    }
    fn stiff(&self) -> bool {
        true
    }
}

/// Prothero–Robinson: `y' = λ (y − g(t)) + g'(t)` with `g = sin t`; from `y(0) = 0`
/// the solution is `y = sin t` whatever λ, stiff for λ ≪ 0.
#[derive(Clone, Copy, Debug)]
pub struct ProtheroRobinson {
    /// λ (negative).
    pub lambda: f64,
    /// The end of the interval.
    pub t_end: f64,
}

impl OdeSystem for ProtheroRobinson {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        dy[0] = self.lambda * (y[0] - t.sin()) + t.cos();
        Ok(())
    }
}

impl ReferenceProblem for ProtheroRobinson {
    fn name(&self) -> &'static str {
        "Prothero–Robinson"
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![0.0]
    }
    fn t_end(&self) -> f64 {
        self.t_end
    }
    fn solution(&self, t: f64) -> Vec<f64> {
        vec![t.sin()]
    }
    fn stiff(&self) -> bool {
        self.lambda < -100.0
    }
}

/// `y' = y²` from `y(0) = 1`: `y = 1/(1 − t)` blows up at [`Blowup::BLOW_UP`]; an
/// integration past it must fail there, not hang.
#[derive(Clone, Copy, Debug, Default)]
pub struct Blowup;

impl Blowup {
    /// The time the solution blows up.
    pub const BLOW_UP: f64 = 1.0;
}

impl OdeSystem for Blowup {
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        dy[0] = y[0] * y[0];
        Ok(())
    }
}
