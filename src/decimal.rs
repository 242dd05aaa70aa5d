//! Fast decimal output of `f64`, in the notation of `format!("{}", x)`.
//!
//! A trajectory is mostly numbers: Fig. 4 on its 0.01 s grid is 3001 × 30 of them,
//! and `core::fmt`'s Grisu was half the run time of `formation simulate`. Żmij
//! (the `zmij` crate, already in the tree through serde_json) finds shortest
//! round-trip digits several times faster; this module only rewrites its
//! scientific notation (`1e-7`, `2.0`) into what `Display` prints (`0.0000001`,
//! `2`). The digits are those of `Display` except in exact ties of the last digit
//! (the value lies halfway between two shortest candidates, e.g.
//! 240958166703015.625): Żmij rounds to even, `Display` up; both parse back to
//! the same double (about 0.25 % of random bit patterns, mostly above 1e13).
/// Appends `x`: the shortest decimal that parses back to `x`, in `Display`'s notation.
#[inline]
pub fn push_f64(out: &mut Vec<u8>, x: f64) {
    let mut buffer = zmij::Buffer::new();
    let a = x.abs();
    // Żmij prints decimal exponents -5..=15 in plain notation; inside this range
    // (rounding only moves the exponent up) there is no `e` to look for.
    if (1e-5..1e15).contains(&a) || a == 0.0 {
        let s = buffer.format_finite(x).as_bytes();
        out.extend_from_slice(s.strip_suffix(b".0").unwrap_or(s));
        return;
    }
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
    fn special_values_print_as_display() {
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
            1e-5,
            -1e-5,
            9.999999999999999e-6,
            f64::from_bits(1e-5f64.to_bits() + 1),
            1e-6,
            999999999999999.9,
            9.999999999999998e14,
            9999999999999998.0,
            1e15 + 0.5,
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

    /// Log-uniform magnitudes across the plain-notation boundaries 1e-5 and 1e15.
    fn boundary_magnitudes() -> impl Strategy<Value = f64> {
        (-7.0..17.0f64, any::<bool>())
            .prop_map(|(e, negative)| if negative { -(10f64.powf(e)) } else { 10f64.powf(e) })
    }

    /// The oracle is `Display`: same notation (no exponent, same length — both are
    /// shortest) and, parsed back, the same double; equal text unless the last digit
    /// is an exact tie.
    fn check(x: f64) -> Result<(), TestCaseError> {
        let (ours, std) = (shown(x), format!("{x}"));
        prop_assert!(!ours.contains('e'), "{ours}");
        prop_assert_eq!(ours.len(), std.len(), "{} vs {}", ours, std);
        if x.is_nan() {
            prop_assert_eq!(ours, std);
        } else {
            let back: f64 = ours.parse().map_err(|e| TestCaseError::fail(format!("{ours}: {e}")))?;
            prop_assert_eq!(back.to_bits(), x.to_bits(), "{} vs {}", ours, std);
            if ours != std {
                // Only the last digit, and only in a tie: std's neighbour.
                prop_assert_eq!(&ours[..ours.len() - 1], &std[..std.len() - 1]);
            }
        }
        Ok(())
    }

    #[test]
    fn a_tie_rounds_to_even_and_still_round_trips() {
        // Exactly −240958166703015.625 (ulp 1/32 here): halfway between …62 and …63.
        let x = -240958166703015.0 - 0.625;
        assert_eq!(shown(x), "-240958166703015.62");
        assert_eq!(format!("{x}"), "-240958166703015.63");
        check(x).unwrap();
    }

    proptest! {
        #[test]
        fn every_bit_pattern_round_trips_in_display_notation(x in any_bits()) {
            check(x)?;
        }

        #[test]
        fn trajectory_values_round_trip_in_display_notation(x in trajectory_values()) {
            check(x)?;
        }

        #[test]
        fn boundary_magnitudes_round_trip_in_display_notation(x in boundary_magnitudes()) {
            check(x)?;
        }
    }
}
