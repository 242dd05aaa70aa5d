//! What the structured Newton solvers ([`super::newton`], [`super::aggregate`])
//! share: LU with partial pivoting of small fixed-size blocks, real or complex, and
//! the vectors they solve in place ([`InPlace`]).

// Index loops mirror LU by rows entry by entry.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, Div, Mul, Neg, Sub};

use nalgebra::Complex;

/// A field entry of the small factorisations: `f64` or `Complex<f64>`.
pub(crate) trait Entry:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// The real number `x` as an entry.
    fn real(x: f64) -> Self;
    /// |x|.
    fn modulus(self) -> f64;
}

impl Entry for f64 {
    #[inline]
    fn real(x: f64) -> Self {
        x
    }
    #[inline]
    fn modulus(self) -> f64 {
        self.abs()
    }
}

impl Entry for Complex<f64> {
    #[inline]
    fn real(x: f64) -> Self {
        Complex::new(x, 0.0)
    }
    #[inline]
    fn modulus(self) -> f64 {
        self.norm()
    }
}

/// A vector solved in place, entry by entry: real ([`Real`]), or complex stored as
/// its real and imaginary parts ([`Split`], as Radau IIA keeps them).
pub(crate) trait InPlace<T> {
    /// Entry i.
    fn get(&self, i: usize) -> T;
    /// Sets entry i.
    fn set(&mut self, i: usize, v: T);
}

/// A real vector.
pub(crate) struct Real<'a>(pub &'a mut [f64]);

impl InPlace<f64> for Real<'_> {
    #[inline]
    fn get(&self, i: usize) -> f64 {
        self.0[i]
    }
    #[inline]
    fn set(&mut self, i: usize, v: f64) {
        self.0[i] = v;
    }
}

/// A complex vector as its real and imaginary parts.
pub(crate) struct Split<'a>(pub &'a mut [f64], pub &'a mut [f64]);

impl InPlace<Complex<f64>> for Split<'_> {
    #[inline]
    fn get(&self, i: usize) -> Complex<f64> {
        Complex::new(self.0[i], self.1[i])
    }
    #[inline]
    fn set(&mut self, i: usize, v: Complex<f64>) {
        self.0[i] = v.re;
        self.1[i] = v.im;
    }
}

/// LU with partial pivoting of an `M×M` matrix, `P A = L U`, stored in place.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SmallLu<T, const M: usize> {
    a: [[T; M]; M],
    piv: [usize; M],
}

impl<T: Entry, const M: usize> SmallLu<T, M> {
    /// `None` if a pivot is zero or not finite.
    #[inline]
    pub(crate) fn factor(mut a: [[T; M]; M]) -> Option<Self> {
        let mut piv: [usize; M] = std::array::from_fn(|i| i);
        for k in 0..M {
            let p = (k..M).max_by(|&i, &j| a[i][k].modulus().total_cmp(&a[j][k].modulus())).unwrap_or(k);
            let m = a[p][k].modulus();
            if !(m > 0.0 && m.is_finite()) {
                return None;
            }
            a.swap(k, p);
            piv.swap(k, p);
            for i in k + 1..M {
                let l = a[i][k] / a[k][k];
                a[i][k] = l;
                for j in k + 1..M {
                    a[i][j] = a[i][j] - l * a[k][j];
                }
            }
        }
        Some(SmallLu { a, piv })
    }

    /// `A⁻¹ b`.
    #[inline]
    pub(crate) fn solve(&self, b: [T; M]) -> [T; M] {
        let a = &self.a;
        let mut x: [T; M] = std::array::from_fn(|i| b[self.piv[i]]);
        for i in 1..M {
            for j in 0..i {
                x[i] = x[i] - a[i][j] * x[j];
            }
        }
        for i in (0..M).rev() {
            for j in i + 1..M {
                x[i] = x[i] - a[i][j] * x[j];
            }
            x[i] = x[i] / a[i][i];
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};
    use proptest::prelude::*;

    /// Entries of a well-posed matrix: a random matrix plus a shifted diagonal.
    fn matrix_entries() -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
        (prop::collection::vec(-3.0f64..3.0, 49), prop::collection::vec(-5.0f64..5.0, 7))
    }

    proptest! {
        /// Against nalgebra's dense LU, real and complex.
        #[test]
        fn small_lu_solves_like_dense_lu((entries, b) in matrix_entries(), shift in 8.0f64..20.0) {
            let a: [[f64; 7]; 7] =
                std::array::from_fn(|i| std::array::from_fn(|j| entries[7 * i + j] + if i == j { shift } else { 0.0 }));
            let lu = SmallLu::factor(a).unwrap();
            let x = lu.solve(std::array::from_fn(|i| b[i]));
            let dense = DMatrix::from_fn(7, 7, |i, j| a[i][j]);
            let xd = dense.lu().solve(&DVector::from_column_slice(&b)).unwrap();
            for i in 0..7 {
                prop_assert!((x[i] - xd[i]).abs() < 1e-12 * (1.0 + xd.abs().max()));
            }
            let ac: [[Complex<f64>; 7]; 7] = std::array::from_fn(|i| {
                std::array::from_fn(|j| Complex::new(a[i][j], if i == j { -0.5 * shift } else { 0.1 * entries[j] }))
            });
            let bc: [Complex<f64>; 7] = std::array::from_fn(|i| Complex::new(b[i], b[6 - i]));
            let xc = SmallLu::factor(ac).unwrap().solve(bc);
            let dc = DMatrix::from_fn(7, 7, |i, j| ac[i][j]);
            let xdc = dc.lu().solve(&DVector::from_fn(7, |i, _| bc[i])).unwrap();
            for i in 0..7 {
                prop_assert!((xc[i] - xdc[i]).norm() < 1e-12 * (1.0 + xdc.iter().map(|z| z.norm()).fold(0.0, f64::max)));
            }
        }
    }

    #[test]
    fn singular_pivots_are_refused() {
        assert!(SmallLu::<f64, 3>::factor([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]).is_none());
        assert!(SmallLu::<f64, 2>::factor([[f64::NAN, 0.0], [0.0, 1.0]]).is_none());
    }
}
