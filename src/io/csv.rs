//! The one number format of every CSV lamina writes (`observables.csv`, `newton.csv`,
//! `eigenvalues.csv`, `branch.csv`, `lamina collect`'s tables, the benchmarks' CSVs).
//!
//! Rule ([`num`]): the shortest decimal that reads back as the same `f64` (round-trip exact),
//! written as Rust's `Display` gives it (`0.3`, `12`, `-1.5`) for `1e-4 <= |x| < 1e16` and `0`, and
//! in exponent form (`2e-5`, `1.5e-10`, `3e16`) outside that range (`-0` keeps its sign), so that neither a long run of
//! zeros nor a 300-digit integer appears. Non-finite values are `NaN`, `inf`, `-inf` (what
//! Python's `float()`, numpy and pandas read). Integers (counts, steps) are written as integers.
//! An empty field means "no value" (e.g. a steady state without eigenvalues).

/// A float in the CSV number format (see the module docs).
pub fn num(x: f64) -> String {
    if x.is_nan() {
        "NaN".into()
    } else if x.is_infinite() {
        (if x > 0.0 { "inf" } else { "-inf" }).into()
    } else if x != 0.0 && !(1e-4..1e16).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// An optional float: [`num`], or the empty field.
pub fn opt(x: Option<f64>) -> String {
    x.map(num).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::num;

    #[test]
    fn the_rule_and_round_trip() {
        for (x, s) in [
            (0.3, "0.3"),
            (2e-5, "2e-5"),
            (1e-4, "0.0001"),
            (0.0, "0"),
            (-0.0, "-0"),
            (12.0, "12"),
            (1e16, "1e16"),
            (9.999e15, "9999000000000000"),
            (-1.5e-10, "-1.5e-10"),
            (f64::NAN, "NaN"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(num(x), s, "{x:e}");
        }
        let mut z = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..10000 {
            z = z.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let x = f64::from_bits(z);
            if x.is_finite() {
                assert_eq!(num(x).parse::<f64>().unwrap().to_bits(), x.to_bits());
            }
        }
    }
}
