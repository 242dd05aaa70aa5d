//! An adaptive Dormand–Prince 5(4) integrator written for the harness, independent of
//! `formation_core::integrator`: the oracle must not share the integrator of the code
//! under test. It reports every accepted step with the accumulated local error
//! estimate, so that a bound is only called falsified when it is exceeded by more
//! than the integration error.

/// The vector field: writes dy/dt at (t, y), `false` on failure.
pub type Field<'a> = dyn FnMut(f64, &[f64], &mut [f64]) -> bool + 'a;

/// Integration settings: tolerances `(rtol, atol)`, largest step, step budget, and
/// times a step must end on (sorted).
pub struct Settings<'a> {
    pub tol: (f64, f64),
    pub h_max: f64,
    pub max_steps: u64,
    pub stops: &'a [f64],
}

/// One accepted step: time, state, and the sum of the local error estimates so far
/// (max-norm, absolute).
pub struct Step<'a> {
    pub t: f64,
    pub y: &'a [f64],
    pub err: f64,
}

/// What stopped the integration early.
#[derive(Debug)]
pub enum Stop {
    /// The vector field failed (non-finite value).
    Field,
    /// The step size fell below resolution or the step budget ran out.
    Steps,
}

const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
    [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
];
/// 5th-order weights minus 4th-order weights.
const E: [f64; 7] =
    [71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0];

/// Integrates `dy/dt = f(t, y)` from `(0, y0)` to `t_end` with tolerances `rtol`,
/// `atol`, steps at most `h_max`, at most `max_steps` attempted steps, and a step
/// ending exactly at every time in `stops` (sorted), calling `visit` after every accepted step (and
/// once at t = 0). `visit` returns `false` to stop.
pub fn integrate(
    f: &mut Field<'_>,
    y0: &[f64],
    t_end: f64,
    settings: &Settings<'_>,
    visit: &mut dyn FnMut(Step<'_>) -> bool,
) -> Result<(), Stop> {
    let Settings { tol: (rtol, atol), h_max, max_steps, stops } = *settings;
    let n = y0.len();
    let mut y = y0.to_vec();
    let mut k = vec![vec![0.0; n]; 7];
    let mut tmp = vec![0.0; n];
    let mut t = 0.0;
    let mut err_sum = 0.0;
    if !visit(Step { t, y: &y, err: 0.0 }) {
        return Ok(());
    }
    if !f(t, &y, &mut k[0]) {
        return Err(Stop::Field);
    }
    let mut h = (h_max * 0.01).clamp(1e-9, 1e-3);
    let mut steps = 0u64;
    while t < t_end {
        steps += 1;
        if steps > max_steps || h < 1e-14 * t_end.max(1.0) {
            return Err(Stop::Steps);
        }
        h = h.min(t_end - t).min(h_max);
        // Land exactly on the next stop (a time where something narrow happens).
        if let Some(&next) = stops.iter().find(|&&x| x > t * (1.0 + 1e-15) + 1e-300 && x < t_end) {
            if t + h > next {
                h = next - t;
            }
        }
        let mut failed = false;
        for s in 1..7 {
            for j in 0..n {
                let mut acc = 0.0;
                for (l, kl) in k.iter().enumerate().take(s) {
                    acc += A[s][l] * kl[j];
                }
                tmp[j] = y[j] + h * acc;
            }
            let (_, tail) = k.split_at_mut(s);
            if !f(t + C[s] * h, &tmp, &mut tail[0]) {
                // A failure inside the step rejects it.
                failed = true;
                break;
            }
        }
        // tmp now holds the 5th-order solution (stage 7 is evaluated at it: FSAL).
        let mut err = 0.0f64;
        let mut est = 0.0f64;
        for j in 0..n {
            let mut e = 0.0;
            for (l, kl) in k.iter().enumerate() {
                e += E[l] * kl[j];
            }
            let e = (h * e).abs();
            let sc = atol + rtol * y[j].abs().max(tmp[j].abs());
            err = err.max(e / sc);
            est = est.max(e);
        }
        if failed || !err.is_finite() {
            h *= 0.25;
            continue;
        }
        if err <= 1.0 {
            t += h;
            y.copy_from_slice(&tmp);
            err_sum += est;
            let (first, rest) = k.split_at_mut(1);
            first[0].copy_from_slice(&rest[5]);
            if !visit(Step { t, y: &y, err: err_sum }) {
                return Ok(());
            }
        }
        let fac = if err == 0.0 { 5.0 } else { (0.9 * err.powf(-0.2)).clamp(0.2, 5.0) };
        h *= fac;
    }
    Ok(())
}
