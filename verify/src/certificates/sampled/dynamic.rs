//! The dynamic loop's linearisation for S (docs/theory.md section 10): the state
//! `z = (x_e, y_e, θ_e, σ, v_e, ω_e)`, the held input `u = (f_v, f_ω, δṡᵢ)` with
//! `f = B̄ δτ` the generalised force of the torques (B̄ is constant and invertible, so
//! holding τ is holding f; the state `(z, u_{k−1}, …)` only changes by a constant
//! similarity), and the estimates held at `Θ̂ = Θ`.
//!
//! With the kinematic `F, G = [G_ν | G_s], K = [K₁₂; K₃]` of p = (v̄, w̄, ϖ),
//! `A = F − GK`, `A_c = F − G_ν K₁₂`, `ν_e = ν − α` (α the law (12), (18) at the state)
//! and the linearisations of (29), (8) and α̇ about the zero-error motion at p:
//!
//! ```text
//! J = J_C + D̄,  J_C = m_c a [[0, −2w̄ϖ], [w̄ϖ, v̄ϖ]]     (∂(C̄(ω)ν)/∂ν)
//! d′ = (v̄′ϖ, ω̄′ϖ),  E = c e₂e₂ᵀ (row ω, column y_e),  c = v̄′ϖ² + v̄ϖ̇
//! ż   = A_c z + G_ν ν_e + G_s δṡ                                      (8)
//! ν̇_e = M̄⁻¹ f − M̄⁻¹ J (ν_e − K₁₂ z) − d′ δṡ + K₁₂ ż + E z            (29), ν̇ − α̇
//! f   = −[M̄ (d′K₃ + K₁₂A + E) + J K₁₂ + S] z − [M̄ K₁₂ G_ν − J_C + K1] ν_e   (34)
//! δṡ  = −K₃ z                                                          (22)
//! ```
//!
//! with `S = [[1, 0, 0, 0], [0, 0, 1, 0]]` (the `(x_e, θ_e)` term of (34)); the torque
//! law is (34) with Θ̂ = Θ: `B̄τ = M̄ α̇ + D̄ α + C̄(ω) ν − K1 ν_e − (x_e, θ_e)` with the
//! controller's α̇ (the continuous-loop formula at the measured state). The closed
//! loop `F_d − G_d K_d = [[A, G_ν], [−M̄⁻¹S, −M̄⁻¹(D̄ + K1)]]` is (32)–(34)
//! linearised (tested).

use formation_core::interval::Interval;

use super::dual::{Dual, DualMatrix};

/// The data of the dynamic loop beyond the kinematic linearisation: the model, K1 and
/// the parameters the linearisation adds to p = (v̄, w̄, ϖ). Intervals: the proof covers
/// every value in them (they enter the enclosures as interval constants).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DynamicModel {
    /// `Θ = (m_c a, M̄11, M̄22, D̄11, D̄12, D̄22)`: points for the file's model, the
    /// `true_within` box for the robust block.
    pub theta: [(f64, f64); 6],
    /// `K1` of (34).
    pub k1: [[f64; 2]; 2],
    /// `v̄′ = dv̄/ds` over s_range.
    pub v_prime: (f64, f64),
    /// `ω̄′ = dω̄/ds` over s_range.
    pub w_prime: (f64, f64),
    /// ω₀ over the run.
    pub omega0: (f64, f64),
    /// ω₀′ over the run.
    pub omega0_prime: (f64, f64),
    /// The ramp `R = 1 − κ1 e^{−κ2 t}` over the run, `[1 − κ1, 1]`.
    pub ramp: (f64, f64),
    /// κ2 of (20).
    pub kappa2: f64,
}

/// `ϖ̇ = ω₀′R + ω₀R′ = ω₀′R + κ2(ω₀ − ϖ)` at `ϖ = ω₀R` (`R′ = κ2(1 − R)`): a
/// function of the coordinate ϖ, so its enclosure narrows with the sub-box.
fn varpi_dot<const N: usize>(model: &DynamicModel, varpi: Dual<N>) -> Dual<N> {
    interval(model.omega0_prime)
        .mul(interval(model.ramp))
        .add(interval(model.omega0).sub(varpi).scale(Interval::point(model.kappa2)))
}

impl DynamicModel {
    /// The model with Θ at the point `theta` (its interval box otherwise).
    pub fn at_theta(&self, theta: [f64; 6]) -> DynamicModel {
        DynamicModel { theta: theta.map(|x| (x, x)), ..*self }
    }
}

fn interval<const N: usize>(x: (f64, f64)) -> Dual<N> {
    Dual::constant(Interval::new(x.0, x.1))
}

fn matrix<const N: usize>(rows: usize, cols: usize, e: &[Dual<N>]) -> DualMatrix<N> {
    let mut m = DualMatrix::zeros(rows, cols);
    for (k, x) in e.iter().enumerate() {
        m.set(k / cols, k % cols, *x);
    }
    m
}

/// `(F_d, G_d, K_d)` at p (and `(v̄′, ω̄′)`, else the model's ranges) from the
/// kinematic `(F, G, K)` at p (module doc).
pub(super) fn fgk<const N: usize>(
    model: &DynamicModel,
    p: [Dual<N>; 3],
    primes: Option<[Dual<N>; 2]>,
    (f, g, k): (DualMatrix<N>, DualMatrix<N>, DualMatrix<N>),
) -> (DualMatrix<N>, DualMatrix<N>, DualMatrix<N>) {
    let [v, w, varpi] = p;
    let [v_prime, w_prime] = primes.unwrap_or([interval(model.v_prime), interval(model.w_prime)]);
    let zero = Dual::<N>::ZERO;
    let c = |x: f64| Dual::<N>::constant(Interval::point(x));
    let th = model.theta.map(interval);
    let (mca, m11, m22, d11, d12, d22) = (th[0], th[1], th[2], th[3], th[4], th[5]);
    let g_nu = g.block(0, 0, 4, 2);
    let g_s = g.block(0, 2, 4, 1);
    let k12 = k.block(0, 0, 2, 4);
    let k3 = k.block(2, 0, 1, 4);
    let a_c = f.sub(&g_nu.mul(&k12));
    let a = a_c.sub(&g_s.mul(&k3));
    let m_bar = matrix(2, 2, &[m11, zero, zero, m22]);
    let m_inv = matrix(2, 2, &[m11.recip(), zero, zero, m22.recip()]);
    let d_bar = matrix(2, 2, &[d11, d12, d12, d22]);
    // ∂(C̄(ω)ν)/∂ν at ν̄ = (v̄ϖ, w̄ϖ): C̄(ω)ν = m_c a (−ω², ωv).
    let (vn, wn) = (v.mul(varpi), w.mul(varpi));
    let j_c = matrix(2, 2, &[zero, mca.mul(wn).scale(Interval::point(-2.0)), mca.mul(wn), mca.mul(vn)]);
    let j = j_c.add(&d_bar);
    let d_prime = matrix(2, 1, &[v_prime.mul(varpi), w_prime.mul(varpi)]);
    // c = v̄′ϖ² + v̄ϖ̇: the y_e term of α̇_ω (d/dt of −y_e v̄ ϖ at fixed y_e).
    let cy = v_prime.mul(varpi).mul(varpi).add(v.mul(varpi_dot(model, varpi)));
    let mut e = DualMatrix::zeros(2, 4);
    e.set(1, 1, cy);
    let s = matrix(2, 4, &[c(1.0), zero, zero, zero, zero, zero, c(1.0), zero]);
    let k1 = matrix(2, 2, &[c(model.k1[0][0]), c(model.k1[0][1]), c(model.k1[1][0]), c(model.k1[1][1])]);

    let mut fd = DualMatrix::zeros(6, 6);
    fd.add_block(0, 0, &a_c);
    fd.add_block(0, 4, &g_nu);
    // ν̇_e's z columns: M̄⁻¹J K₁₂ + K₁₂ A_c + E; its ν_e columns: −M̄⁻¹J + K₁₂ G_ν.
    fd.add_block(4, 0, &m_inv.mul(&j).mul(&k12).add(&k12.mul(&a_c)).add(&e));
    fd.add_block(4, 4, &k12.mul(&g_nu).sub(&m_inv.mul(&j)));
    let mut gd = DualMatrix::zeros(6, 3);
    gd.add_block(0, 2, &g_s);
    gd.add_block(4, 0, &m_inv);
    gd.add_block(4, 2, &k12.mul(&g_s).sub(&d_prime));
    let mut kd = DualMatrix::zeros(3, 6);
    // f = −K_d[0..2] (z, ν_e): M̄ δα̇ + D̄ δα + J_C δν − K1 ν_e − S z with δα = −K₁₂ z,
    // δν = ν_e − K₁₂ z, δα̇ = −(d′K₃ + K₁₂A + E) z − K₁₂ G_ν ν_e.
    kd.add_block(0, 0, &m_bar.mul(&d_prime.mul(&k3).add(&k12.mul(&a)).add(&e)).add(&j.mul(&k12)).add(&s));
    kd.add_block(0, 4, &m_bar.mul(&k12).mul(&g_nu).sub(&j_c).add(&k1));
    kd.add_block(2, 0, &k3);
    (fd, gd, kd)
}
