//! The coefficients of the two Runge–Kutta methods as data: Butcher tableaux
//! `(c, A, b)` and what each method adds to its tableau (error estimate, dense
//! output, RADAU5's transformation). The integrators read these tables; the tests
//! check that each tableau satisfies its order conditions (Hairer, Nørsett, Wanner,
//! *Solving ODEs I*, II.2, Table 2.2: `Σ bᵢ Φᵢ(τ) = 1/γ(τ)` for every rooted tree τ
//! up to the order).

/// A Butcher tableau of `S` stages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ButcherTableau<const S: usize> {
    /// Nodes `c`.
    pub c: [f64; S],
    /// The Runge–Kutta matrix `A` (strictly lower triangular for an explicit method).
    pub a: [[f64; S]; S],
    /// Weights `b`.
    pub b: [f64; S],
    /// The classical order of `b`.
    pub order: usize,
}

/// Dormand–Prince 5(4): the tableau, its embedded error estimate and its continuous
/// extension.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DormandPrince {
    /// The seven-stage tableau; the last row of `A` equals `b` (first same as last).
    pub tableau: ButcherTableau<7>,
    /// Error coefficients `e = b − b̂` as published (DOPRI5's E1 … E7), so that the
    /// estimate `h Σ eᵢ kᵢ` does not round a difference of nearly equal weights.
    pub error: [f64; 7],
    /// The order of the embedded weights `b̂ = b − e`.
    pub embedded_order: usize,
    /// Shampine's fourth-order dense output (DOPRI5's CONTD5 coefficients D1 … D7).
    pub dense: [f64; 7],
}

/// The Dormand–Prince 5(4) coefficients (*Solving ODEs I*, II.5, Table 5.2; code DOPRI5).
pub const DOPRI5: DormandPrince = DormandPrince {
    tableau: ButcherTableau {
        c: [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0],
        a: [
            [0.0; 7],
            [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0, 0.0],
            [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0, 0.0],
            [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0, 0.0],
            [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0],
        ],
        b: [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0],
        order: 5,
    },
    error: [
        71.0 / 57600.0,
        0.0,
        -71.0 / 16695.0,
        71.0 / 1920.0,
        -17253.0 / 339200.0,
        22.0 / 525.0,
        -1.0 / 40.0,
    ],
    embedded_order: 4,
    dense: [
        -12715105075.0 / 11282082432.0,
        0.0,
        87487479700.0 / 32700410799.0,
        -10690763975.0 / 1880347072.0,
        701980252875.0 / 199316789632.0,
        -1453857185.0 / 822651844.0,
        69997945.0 / 29380423.0,
    ],
};

/// Radau IIA of order 5: the tableau and what RADAU5 derives from it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RadauIia {
    /// The three-stage tableau; `b` is the last row of `A` (stiffly accurate), `c₃ = 1`.
    pub tableau: ButcherTableau<3>,
    /// RADAU5's transformation T (columns: real eigenvector of A⁻¹, then the real and
    /// imaginary parts of a complex one), so that `T⁻¹ A⁻¹ T = [[γ,0,0],[0,α,−β],[0,β,α]]`.
    pub t: [[f64; 3]; 3],
    /// T⁻¹ (RADAU5's TI).
    pub t_inv: [[f64; 3]; 3],
    /// The real eigenvalue γ of A⁻¹ (RADAU5's U1 after inversion).
    pub gamma: f64,
    /// The complex eigenvalues `α ± iβ` of A⁻¹ (RADAU5's ALPH, BETA after inversion).
    pub alpha: f64,
    /// See [`RadauIia::alpha`].
    pub beta: f64,
    /// The error estimate's weights on the stage increments, times h (radau5.f,
    /// ESTRAD's DD1, DD2, DD3: `−(13 + 7√6)/3`, `(−13 + 7√6)/3`, `−1/3`).
    pub error: [f64; 3],
}

/// The Radau IIA (order 5) coefficients (*Solving ODEs II*, IV.5, Table 5.6; code
/// RADAU5). The entries with √6 and the eigenvalues (closed forms with ∛81 and ∛9)
/// are their closed forms rounded to f64, checked against them in the tests.
#[allow(clippy::excessive_precision)] // RADAU5's constants, digits as published
pub const RADAU_IIA: RadauIia = RadauIia {
    tableau: ButcherTableau {
        // c₁,₂ = (4 ∓ √6)/10, c₃ = 1.
        c: [0.15505102572168222, 0.6449489742783178, 1.0],
        // (88 − 7√6)/360, (296 − 169√6)/1800, (−2 + 3√6)/225;
        // (296 + 169√6)/1800, (88 + 7√6)/360, (−2 − 3√6)/225;
        // (16 − √6)/36, (16 + √6)/36, 1/9.
        a: [
            [0.19681547722366044, -0.06553542585019838, 0.02377097434822015],
            [0.3944243147390873, 0.29207341166522843, -0.04154875212599792],
            [0.37640306270046725, 0.5124858261884216, 1.0 / 9.0],
        ],
        b: [0.37640306270046725, 0.5124858261884216, 1.0 / 9.0],
        order: 5,
    },
    t: [
        [9.123_239_487_089_294_279_2e-2, -0.141_255_295_020_954_208_43, -3.002_919_410_514_742_449_2e-2],
        [0.241_717_932_707_107_018_96, 0.204_129_352_293_799_931_99, 0.382_942_112_757_261_937_79],
        [0.966_048_182_615_092_936_19, 1.0, 0.0],
    ],
    t_inv: [
        [4.325_579_890_063_155_351, 0.339_199_251_815_809_869_54, 0.541_770_539_935_874_871_19],
        [-4.178_718_591_551_904_727_3, -0.327_682_820_761_062_387_08, 0.476_623_554_500_550_451_96],
        [-0.502_872_634_945_786_875_95, 2.571_926_949_855_605_429_2, -0.596_039_204_828_224_924_97],
    ],
    gamma: 3.6378342527444962,
    alpha: 2.6810828736277523,
    beta: 3.0504301992474105,
    error: [-10.048809399827414, 1.382142733160748, -1.0 / 3.0],
};

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    /// The rooted trees up to `order`, each as its children (indices of smaller
    /// trees, non-increasing), with their orders: order n is a root over every
    /// multiset of trees whose orders sum to n − 1.
    fn rooted_trees(order: usize) -> Vec<(usize, Vec<usize>)> {
        fn extend(
            trees: &[(usize, Vec<usize>)],
            left: usize,
            max_index: usize,
            children: &mut Vec<usize>,
            out: &mut Vec<Vec<usize>>,
        ) {
            if left == 0 {
                out.push(children.clone());
                return;
            }
            for i in (0..=max_index).rev() {
                if trees[i].0 <= left {
                    children.push(i);
                    extend(trees, left - trees[i].0, i, children, out);
                    children.pop();
                }
            }
        }
        let mut trees = vec![(1, Vec::new())];
        for n in 2..=order {
            let mut new = Vec::new();
            extend(&trees, n - 1, trees.len() - 1, &mut Vec::new(), &mut new);
            trees.extend(new.into_iter().map(|c| (n, c)));
        }
        trees
    }

    /// Checks `Σ bᵢ Φᵢ(τ) = 1/γ(τ)` for every tree up to `order`, where the stage
    /// weights are `Φ(•) = 1`, `Φ([τ₁ … τₘ]) = Π (A Φ(τₖ))` (componentwise) and
    /// `γ([τ₁ … τₘ]) = |τ| Π γ(τₖ)`; and `c = A·1`.
    fn assert_order_conditions<const S: usize>(c: &[f64; S], a: &[[f64; S]; S], b: &[f64; S], order: usize) {
        for i in 0..S {
            let row: f64 = a[i].iter().sum();
            assert!((row - c[i]).abs() < 1e-15, "c[{i}] = {} but row sum {row}", c[i]);
        }
        let trees = rooted_trees(order);
        let mut phi: Vec<[f64; S]> = Vec::new();
        let mut gamma: Vec<f64> = Vec::new();
        for (n, children) in &trees {
            let mut p = [1.0; S];
            let mut g = *n as f64;
            for &k in children {
                for (i, pi) in p.iter_mut().enumerate() {
                    *pi *= (0..S).map(|j| a[i][j] * phi[k][j]).sum::<f64>();
                }
                g *= gamma[k];
            }
            let lhs: f64 = b.iter().zip(&p).map(|(bi, pi)| bi * pi).sum();
            assert!((lhs - 1.0 / g).abs() < 1e-14, "tree of order {n} {children:?}: {lhs} vs 1/{g}");
            phi.push(p);
            gamma.push(g);
        }
    }

    #[test]
    fn there_are_1_1_2_4_9_trees_of_orders_1_to_5() {
        let trees = rooted_trees(5);
        let count = |n| trees.iter().filter(|t| t.0 == n).count();
        assert_eq!([1, 2, 3, 4, 5].map(count), [1, 1, 2, 4, 9]);
    }

    #[test]
    fn dormand_prince_has_orders_5_and_4() {
        let t = &DOPRI5.tableau;
        assert_order_conditions(&t.c, &t.a, &t.b, t.order);
        let b_hat: [f64; 7] = std::array::from_fn(|i| t.b[i] - DOPRI5.error[i]);
        assert_order_conditions(&t.c, &t.a, &b_hat, DOPRI5.embedded_order);
        // First same as last: stage 7 is f at the new point.
        assert_eq!(t.a[6], t.b);
        // The dense output is exact for y' = const only if its correction term,
        // h Σ dᵢ kᵢ times θ²(1 − θ)², vanishes there: Σ dᵢ = 0.
        assert!(DOPRI5.dense.iter().sum::<f64>().abs() < 1e-12);
    }

    #[test]
    fn radau_iia_has_order_5() {
        let t = &RADAU_IIA.tableau;
        assert_order_conditions(&t.c, &t.a, &t.b, t.order);
        // Stiffly accurate: b is A's last row, c₃ = 1.
        assert_eq!(t.a[2], t.b);
        assert_eq!(t.c[2], 1.0);
    }

    #[test]
    fn radau_iia_entries_are_their_closed_forms() {
        let ulp = |x: f64, y: f64| (x - y).abs() <= 2.0 * f64::EPSILON * y.abs();
        let sq6 = 6f64.sqrt();
        let t = &RADAU_IIA.tableau;
        assert!(ulp(t.c[0], (4.0 - sq6) / 10.0) && ulp(t.c[1], (4.0 + sq6) / 10.0));
        let a = [
            [(88.0 - 7.0 * sq6) / 360.0, (296.0 - 169.0 * sq6) / 1800.0, (-2.0 + 3.0 * sq6) / 225.0],
            [(296.0 + 169.0 * sq6) / 1800.0, (88.0 + 7.0 * sq6) / 360.0, (-2.0 - 3.0 * sq6) / 225.0],
            [(16.0 - sq6) / 36.0, (16.0 + sq6) / 36.0, 1.0 / 9.0],
        ];
        for (i, (row, exact)) in t.a.iter().zip(&a).enumerate() {
            for (j, (x, y)) in row.iter().zip(exact).enumerate() {
                assert!(ulp(*x, *y), "A[{i}][{j}]");
            }
        }
        let e = RADAU_IIA.error;
        assert!(ulp(e[0], -(13.0 + 7.0 * sq6) / 3.0) && ulp(e[1], (-13.0 + 7.0 * sq6) / 3.0));
        // The eigenvalues of A from their closed forms, inverted.
        let (c81, c9) = (81f64.cbrt(), 9f64.cbrt());
        let u1 = (6.0 + c81 - c9) / 30.0;
        let alph = (12.0 - c81 + c9) / 60.0;
        let beta = (c81 + c9) * 3f64.sqrt() / 60.0;
        let cno = alph * alph + beta * beta;
        assert!(ulp(RADAU_IIA.gamma, 1.0 / u1));
        assert!(ulp(RADAU_IIA.alpha, alph / cno) && ulp(RADAU_IIA.beta, beta / cno));
    }

    fn m3(a: [[f64; 3]; 3]) -> Matrix3<f64> {
        Matrix3::from_fn(|i, j| a[i][j])
    }

    #[test]
    fn transformation_block_diagonalises_a_inverse() {
        let a = m3(RADAU_IIA.tableau.a);
        let t = m3(RADAU_IIA.t);
        let ti = m3(RADAU_IIA.t_inv);
        assert!((t * ti - Matrix3::identity()).abs().max() < 1e-14);
        let lam = ti * a.try_inverse().unwrap() * t;
        let (g, al, be) = (RADAU_IIA.gamma, RADAU_IIA.alpha, RADAU_IIA.beta);
        let expect = Matrix3::new(g, 0.0, 0.0, 0.0, al, -be, 0.0, be, al);
        assert!((lam - expect).abs().max() < 1e-12, "{lam}");
    }
}
