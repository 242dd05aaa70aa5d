//! Decimal strings of certified numbers rounded in the direction that keeps a summary
//! true: `α ≥ 0.066567` must not print a digit above what is proved, nor
//! `ρ ≤ 0.996678` one below. Nearest rounding (`{:.6}`) does both half the time.
//!
//! The decimal is cut from the exact expansion of the double (every finite double has
//! one of at most 1,074 fractional digits), so the direction holds exactly.

/// `x` with `digits` decimals, rounded toward −∞.
pub(crate) fn down(x: f64, digits: usize) -> String {
    fixed(x, digits, false)
}

/// `x` with `digits` decimals, rounded toward +∞.
pub(crate) fn up(x: f64, digits: usize) -> String {
    fixed(x, digits, true)
}

/// `x` in scientific notation with `digits` decimals in the mantissa (as `{:.N e}`
/// writes it), rounded toward −∞.
pub(crate) fn down_e(x: f64, digits: usize) -> String {
    scientific(x, digits, false)
}

/// [`down_e`] rounded toward +∞.
pub(crate) fn up_e(x: f64, digits: usize) -> String {
    scientific(x, digits, true)
}

/// The exact decimal expansion of |x|: integer digits and fractional digits.
fn expansion(x: f64) -> (String, String) {
    let s = format!("{:.1100}", x.abs());
    let (int, frac) = s.split_once('.').unwrap_or((&s, ""));
    (int.to_string(), frac.trim_end_matches('0').to_string())
}

/// Adds one unit in the last place of a string of decimal digits; whether it carried
/// out of the first digit (the string is then one digit longer).
fn increment(digits: &mut Vec<u8>) -> bool {
    for d in digits.iter_mut().rev() {
        if *d == b'9' {
            *d = b'0';
        } else {
            *d += 1;
            return false;
        }
    }
    digits.insert(0, b'1');
    true
}

/// Whether the magnitude is rounded up: toward +∞ for positive x, toward −∞ for
/// negative x.
fn away_from_zero(x: f64, up: bool) -> bool {
    up != x.is_sign_negative()
}

fn fixed(x: f64, digits: usize, up: bool) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let (int, frac) = expansion(x);
    let mut kept: Vec<u8> = int.bytes().collect();
    kept.extend(frac.bytes().chain(std::iter::repeat(b'0')).take(digits));
    let rest_nonzero = frac.len() > digits;
    if rest_nonzero && away_from_zero(x, up) {
        increment(&mut kept);
    }
    // The last `digits` are the fraction (a carry lengthens the integer part).
    let (i, f) = kept.split_at(kept.len() - digits);
    let mut s = String::from_utf8(i.to_vec()).unwrap_or_default();
    if digits > 0 {
        s.push('.');
        s.push_str(std::str::from_utf8(f).unwrap_or_default());
    }
    let zero = kept.iter().all(|d| *d == b'0');
    if x.is_sign_negative() && !zero {
        s.insert(0, '-');
    }
    s
}

fn scientific(x: f64, digits: usize, up: bool) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return format!("{:.*e}", digits, 0.0);
    }
    let (int, frac) = expansion(x);
    // All significant digits, and the decimal exponent of the first.
    let all: String = format!("{int}{frac}");
    let first = all.bytes().position(|d| d != b'0').unwrap_or(0);
    let mut exponent = int.len() as i64 - 1 - first as i64;
    let sig: Vec<u8> = all.bytes().skip(first).collect();
    let mut kept: Vec<u8> = sig.iter().copied().chain(std::iter::repeat(b'0')).take(digits + 1).collect();
    let rest_nonzero = sig.len() > digits + 1 && sig[digits + 1..].iter().any(|d| *d != b'0');
    if rest_nonzero && away_from_zero(x, up) && increment(&mut kept) {
        kept.pop();
        exponent += 1;
    }
    let mut s = String::new();
    if x.is_sign_negative() {
        s.push('-');
    }
    s.push(kept[0] as char);
    if digits > 0 {
        s.push('.');
        s.push_str(std::str::from_utf8(&kept[1..]).unwrap_or_default());
    }
    s.push_str(&format!("e{exponent}"));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The decimal, parsed exactly as a rational against x: the exact check uses the
    /// expansion itself (a string compare of aligned digits).
    fn exact_cmp(decimal: &str, x: f64) -> std::cmp::Ordering {
        let to_rational = |s: &str| -> (bool, String, String) {
            let neg = s.starts_with('-');
            let s = s.trim_start_matches('-');
            let (mantissa, exp) = match s.split_once('e') {
                Some((m, e)) => (m.to_string(), e.parse::<i64>().unwrap()),
                None => (s.to_string(), 0),
            };
            let (i, f) = mantissa.split_once('.').unwrap_or((&mantissa, ""));
            let mut digits = format!("{i}{f}");
            let mut point = i.len() as i64 + exp;
            while point <= 0 {
                digits.insert(0, '0');
                point += 1;
            }
            while point as usize > digits.len() {
                digits.push('0');
            }
            let (a, b) = digits.split_at(point as usize);
            (neg, a.trim_start_matches('0').to_string(), b.trim_end_matches('0').to_string())
        };
        let (na, ia, fa) = to_rational(decimal);
        let (nb, ib, fb) = to_rational(&format!("{:.1100}", x));
        let mag = ia.len().cmp(&ib.len()).then(ia.cmp(&ib)).then_with(|| {
            let n = fa.len().max(fb.len());
            let pad = |s: &str| format!("{s:0<n$}");
            pad(&fa).cmp(&pad(&fb))
        });
        let zero_a = ia.is_empty() && fa.is_empty();
        let zero_b = ib.is_empty() && fb.is_empty();
        match (na && !zero_a, nb && !zero_b) {
            (false, false) => mag,
            (true, true) => mag.reverse(),
            (true, false) => std::cmp::Ordering::Less,
            (false, true) => std::cmp::Ordering::Greater,
        }
    }

    #[test]
    fn known_values() {
        assert_eq!(down(0.06656770777506954, 6), "0.066567");
        assert_eq!(up(0.9966771475456131, 6), "0.996678");
        assert_eq!(up(0.5, 3), "0.500");
        assert_eq!(down(-0.25, 1), "-0.3");
        assert_eq!(up(-0.25, 1), "-0.2");
        assert_eq!(up(9.9999, 2), "10.00");
        assert_eq!(down(1e-9, 3), "0.000");
        assert_eq!(down_e(1.23456e-7, 3), "1.234e-7");
        assert_eq!(up_e(1.23456e-7, 3), "1.235e-7");
        assert_eq!(up_e(9.99991e3, 3), "1.000e4");
        assert_eq!(down_e(-2.5, 0), "-3e0");
        assert_eq!(down_e(0.0, 2), "0.00e0");
        assert_eq!(up(f64::INFINITY, 2), "inf");
    }

    proptest! {
        /// The direction holds exactly, and the string is within one unit of the last
        /// place of nearest rounding (what `{:.N}` prints).
        #[test]
        fn the_rounding_goes_the_stated_way(
            x in prop_oneof![-1e6..1e6f64, -1e-6..1e-6f64, 1e-300..1e300f64],
            digits in 0usize..9,
        ) {
            use std::cmp::Ordering::*;
            let (lo, hi) = (down(x, digits), up(x, digits));
            prop_assert_ne!(exact_cmp(&lo, x), Greater, "{} > {}", lo, x);
            prop_assert_ne!(exact_cmp(&hi, x), Less, "{} < {}", hi, x);
            let unit = 10f64.powi(-(digits as i32));
            let (l, h): (f64, f64) = (lo.parse().unwrap(), hi.parse().unwrap());
            prop_assert!(h - l <= unit * (1.0 + 1e-9) + 1e-15 * x.abs(), "{} .. {}", lo, hi);
            let (le, he) = (down_e(x, digits), up_e(x, digits));
            prop_assert_ne!(exact_cmp(&le, x), Greater, "{} > {}", le, x);
            prop_assert_ne!(exact_cmp(&he, x), Less, "{} < {}", he, x);
            let nearest: f64 = format!("{:.*e}", digits, x).parse().unwrap();
            let (l, h): (f64, f64) = (le.parse().unwrap(), he.parse().unwrap());
            prop_assert!(l <= nearest && nearest <= h, "{} .. {} vs {}", le, he, nearest);
        }
    }
}
