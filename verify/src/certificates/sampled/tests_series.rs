//! The enclosures of `e^{X}` and of its integral `φ₁(X) = ∫₀¹ e^{Xs} ds` (docs/theory.md
//! section 10) against the series summed in double-double arithmetic (about 32
//! digits, far below f64's rounding): random matrices up to ‖X‖∞ = 8, and the
//! matrices `F T` of the kinematic and dynamic loops S discretises.

use nalgebra::DMatrix;
use proptest::prelude::*;

use formation_core::interval::Interval;

use super::dual::{phi1, Dual, DualMatrix};
use super::tests_dynamic::ETSRO;
use super::{Plant, SampledLoop};
use crate::certificates::local_rate::scenario1;

/// A double-double number `hi + lo`, |lo| ≤ ulp(hi)/2.
#[derive(Clone, Copy, Debug)]
struct Dd {
    hi: f64,
    lo: f64,
}

impl Dd {
    const ZERO: Dd = Dd { hi: 0.0, lo: 0.0 };

    fn from(x: f64) -> Dd {
        Dd { hi: x, lo: 0.0 }
    }

    /// Knuth's two-sum, renormalised.
    fn add(self, o: Dd) -> Dd {
        let s = self.hi + o.hi;
        let bb = s - self.hi;
        let e = (self.hi - (s - bb)) + (o.hi - bb);
        let lo = e + self.lo + o.lo;
        let hi = s + lo;
        Dd { hi, lo: lo - (hi - s) }
    }

    fn neg(self) -> Dd {
        Dd { hi: -self.hi, lo: -self.lo }
    }

    /// The exact product of the leading parts by fma, plus the cross terms.
    fn mul(self, o: Dd) -> Dd {
        let p = self.hi * o.hi;
        let e = self.hi.mul_add(o.hi, -p);
        let lo = e + (self.hi * o.lo + self.lo * o.hi);
        let hi = p + lo;
        Dd { hi, lo: lo - (hi - p) }
    }

    /// Division by a small positive integer: one Newton correction of the quotient.
    fn div_int(self, k: f64) -> Dd {
        let q = self.hi / k;
        let r = self.add(Dd::from(q).mul(Dd::from(k)).neg());
        Dd::from(q).add(Dd::from((r.hi + r.lo) / k))
    }

    /// Whether `self` lies in `[a, b]`, decided in double-double.
    fn within(self, x: Interval) -> bool {
        let above = self.add(Dd::from(x.lo()).neg());
        let below = Dd::from(x.hi()).add(self.neg());
        above.hi + above.lo >= 0.0 && below.hi + below.lo >= 0.0
    }
}

/// `(φ₁(X), e^X)` by the series in double-double, summed until the terms are below
/// 1e-36 of the sum for 10 orders running (the largest term is passed by then).
fn series(x: &DMatrix<f64>) -> (Vec<Vec<Dd>>, Vec<Vec<Dd>>) {
    let n = x.nrows();
    let eye = |i: usize, j: usize| Dd::from(if i == j { 1.0 } else { 0.0 });
    let mut term: Vec<Vec<Dd>> = (0..n).map(|i| (0..n).map(|j| eye(i, j)).collect()).collect();
    let mut phi = term.clone();
    let mut exp: Vec<Vec<Dd>> = (0..n).map(|i| (0..n).map(|j| eye(i, j)).collect()).collect();
    let mut quiet = 0;
    for j in 1..400 {
        // term = X^j / (j+1)!, so X^j/j! = (j+1)·term.
        let next: Vec<Vec<Dd>> = (0..n)
            .map(|r| {
                (0..n)
                    .map(|c| {
                        (0..n)
                            .fold(Dd::ZERO, |s, k| s.add(term[r][k].mul(Dd::from(x[(k, c)]))))
                            .div_int(f64::from(j + 1))
                    })
                    .collect()
            })
            .collect();
        term = next;
        let mut big = 0.0f64;
        for r in 0..n {
            for c in 0..n {
                phi[r][c] = phi[r][c].add(term[r][c]);
                exp[r][c] = exp[r][c].add(term[r][c].mul(Dd::from(f64::from(j + 1))));
                big = big.max(term[r][c].hi.abs() * f64::from(j + 1));
            }
        }
        quiet = if big < 1e-36 { quiet + 1 } else { 0 };
        if quiet >= 10 {
            break;
        }
    }
    (phi, exp)
}

/// φ₁(X) and e^X = I + X φ₁(X) enclosed as S builds them, and the oracle in them.
fn assert_enclosed(x: &DMatrix<f64>) -> Result<(), TestCaseError> {
    let n = x.nrows();
    let mut xi = DualMatrix::<0>::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            xi.set(i, j, Dual::constant(Interval::point(x[(i, j)])));
        }
    }
    let phi = phi1(&xi).expect("the series settles for ‖X‖∞ ≤ 8");
    let exp = DualMatrix::identity(n).add(&xi.mul(&phi));
    let (want_phi, want_exp) = series(x);
    for i in 0..n {
        for j in 0..n {
            let (p, e) = (phi.at(i, j).v, exp.at(i, j).v);
            prop_assert!(want_phi[i][j].within(p), "φ₁[{i}][{j}] = {:e} not in {p}", want_phi[i][j].hi);
            prop_assert!(want_exp[i][j].within(e), "e^X[{i}][{j}] = {:e} not in {e}", want_exp[i][j].hi);
            // Tight as well: within 1e-12 of the entries' scale.
            prop_assert!(p.width() <= 1e-12 * (1.0 + want_phi[i][j].hi.abs()), "φ₁[{i}][{j}]: {p}");
        }
    }
    Ok(())
}

/// Random square matrices of dimension 1–9, scaled to ‖X‖∞ up to 8.
fn matrices() -> impl Strategy<Value = DMatrix<f64>> {
    (1usize..10, proptest::collection::vec(-1.0f64..1.0, 81), 0.0f64..8.0).prop_map(|(n, e, norm)| {
        let m = DMatrix::from_fn(n, n, |i, j| e[i * 9 + j]);
        let row = (0..n).map(|i| m.row(i).iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max);
        if row > 0.0 {
            m * (norm / row)
        } else {
            m
        }
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn phi1_and_the_exponential_enclose_the_double_double_series(x in matrices()) {
        assert_enclosed(&x)?;
    }
}

/// `F r` of the loops S discretises: Fig. 4's kinematic loop at T = 50 ms and the
/// EtsRo torque loop (fast modes near 390 s⁻¹) at T = 5 ms, at the corners of their
/// p-boxes, for r = T and r = T/3 (a delay's split of the period).
#[test]
fn the_loops_exponentials_enclose_the_double_double_series() {
    let model = super::tests_dynamic::model(ETSRO, [25.0, 35.0], [1e-4, -6e-4], 1.5, 0.8);
    let kinematic = SampledLoop::new(scenario1(2.0, 1.0, 0.5), 0.05, 0.0).unwrap();
    let dynamic =
        SampledLoop::new(scenario1(0.04, 2.0, 1.0), 0.005, 0.0).unwrap().with_plant(Plant::Dynamic(model));
    for (sl, t) in [(kinematic, 0.05), (dynamic, 0.005)] {
        for p in sl.grid(2) {
            let (f, _, _) = sl.fgk(p.map(|x| Dual::<0>::constant(Interval::point(x))));
            let f = DMatrix::from_fn(f.rows, f.cols, |i, j| f.at(i, j).v.mid());
            for r in [t, t / 3.0] {
                assert_enclosed(&(&f * r)).unwrap();
            }
        }
    }
}
