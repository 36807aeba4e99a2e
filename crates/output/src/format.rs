//! Number formatting shared by the text formats (CSV, XML attributes).

/// Formats `x` so that parsing the text gives back exactly the same `f64` (shortest
/// round-trip representation): plain decimals for 1e-4 <= |x| < 1e15, exponent form otherwise.
/// Non-finite values are written `NaN`, `inf`, `-inf` (accepted by Rust's and Python's parsers).
pub fn fmt_f64(x: f64) -> String {
    if x.is_nan() {
        "NaN".to_string()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.to_string()
    } else if x == 0.0 || (1e-4..1e15).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_exactly() {
        let values = [
            0.0,
            -0.0,
            1.0,
            0.1,
            1.0 / 3.0,
            std::f64::consts::PI * 1e-9,
            6.02214076e23,
            -2.5e-300,
            f64::MIN_POSITIVE,
            f64::MAX,
            1e-4,
            9.999999999999999e14,
            1e15,
        ];
        for v in values {
            let s = fmt_f64(v);
            let back: f64 = s.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v} -> {s} -> {back}");
        }
        assert_eq!(fmt_f64(0.5), "0.5");
        assert_eq!(fmt_f64(1e-7), "1e-7");
        assert!(fmt_f64(f64::NAN).parse::<f64>().unwrap().is_nan());
        assert_eq!(
            fmt_f64(f64::INFINITY).parse::<f64>().unwrap(),
            f64::INFINITY
        );
        assert_eq!(
            fmt_f64(f64::NEG_INFINITY).parse::<f64>().unwrap(),
            f64::NEG_INFINITY
        );
    }
}
