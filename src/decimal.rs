//! Fast decimal output of `f64`, byte-identical to `format!("{}", x)`.
//!
//! A trajectory is mostly numbers: Fig. 4 on its 0.01 s grid is 3001 × 30 of them,
//! and `core::fmt`'s Grisu was half the run time of `formation simulate`. Żmij
//! (the `zmij` crate, already in the tree through serde_json) finds the same
//! shortest round-trip digits several times faster; this module only rewrites its
//! scientific notation (`1e-7`, `2.0`) into what `Display` prints (`0.0000001`,
//! `2`), so files do not change with the formatter.

/// Appends `x` as `format!("{x}")` would.
#[inline]
pub fn push_f64(out: &mut Vec<u8>, x: f64) {
    let mut buffer = zmij::Buffer::new();
    let s = buffer.format(x).as_bytes();
    let Some(e) = s.iter().position(|&b| b == b'e') else {
        // Plain notation; `Display` omits a fractional part of zero.
        let s = s.strip_suffix(b".0").unwrap_or(s);
        out.extend_from_slice(s);
        return;
    };
    let (mantissa, exponent) = (&s[..e], &s[e + 1..]);
    let (negative, mantissa) = match mantissa.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, mantissa),
    };
    let exponent: i32 = std::str::from_utf8(exponent).ok().and_then(|x| x.parse().ok()).unwrap_or(0);
    if negative {
        out.push(b'-');
    }
    // mantissa = d[.ddd]: the decimal point sits after `point` digits of `digits`.
    let (int, frac) = match mantissa.iter().position(|&b| b == b'.') {
        Some(p) => (&mantissa[..p], &mantissa[p + 1..]),
        None => (mantissa, &[][..]),
    };
    let len = (int.len() + frac.len()) as i32;
    let point = int.len() as i32 + exponent;
    let digit =
        |k: i32| if (k as usize) < int.len() { int[k as usize] } else { frac[k as usize - int.len()] };
    if point <= 0 {
        out.extend_from_slice(b"0.");
        out.extend(std::iter::repeat_n(b'0', (-point) as usize));
        out.extend((0..len).map(digit));
    } else if point >= len {
        out.extend((0..len).map(digit));
        out.extend(std::iter::repeat_n(b'0', (point - len) as usize));
    } else {
        out.extend((0..point).map(digit));
        out.push(b'.');
        out.extend((point..len).map(digit));
    }
}

#[cfg(test)]
mod tests {
    use super::push_f64;
    use proptest::prelude::*;

    fn shown(x: f64) -> String {
        let mut v = Vec::new();
        push_f64(&mut v, x);
        String::from_utf8(v).expect("ASCII")
    }

    #[test]
    fn special_values_match_display() {
        for x in [
            0.0,
            -0.0,
            2.0,
            -2.0,
            1e-7,
            1.2345e-7,
            1e20,
            1.5e16,
            1e15,
            1e16,
            123456789012345680.0,
            0.001,
            3.208415336228751,
            -85.83033434521961,
            1e300,
            -1e-300,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(shown(x), format!("{x}"), "{x:e}");
        }
    }

    /// Every bit pattern: finite values of every magnitude, NaNs, infinities.
    fn any_bits() -> impl Strategy<Value = f64> {
        any::<u64>().prop_map(f64::from_bits)
    }

    /// Values of the size a trajectory holds.
    fn trajectory_values() -> impl Strategy<Value = f64> {
        (-1e4..1e4f64).prop_union(-1e-3..1e-3f64)
    }

    proptest! {
        #[test]
        fn every_bit_pattern_matches_display(x in any_bits()) {
            prop_assert_eq!(shown(x), format!("{x}"));
        }

        #[test]
        fn trajectory_values_match_display(x in trajectory_values()) {
            prop_assert_eq!(shown(x), format!("{x}"));
        }
    }
}
