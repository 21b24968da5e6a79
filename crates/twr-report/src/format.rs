//! Numbers and names as the report writes them: table cells to a number of
//! significant digits, and names made safe for figure ids (which name PNG files).

/// `v` to `sig` significant digits for tables: plain from 1e-3 to 1e6, scientific
/// outside; `-` for NaN, `inf` for an infinity.
pub fn fmt_sig(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return if v.is_nan() { "-".into() } else { "inf".into() };
    }
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10().floor() as i32;
    if !(-3..6).contains(&e) {
        let d = sig.saturating_sub(1);
        return format!("{v:.d$e}");
    }
    let d = (sig as i32 - 1 - e).clamp(0, 12) as usize;
    format!("{v:.d$}")
}

/// A fraction as a percentage to 4 significant digits.
pub(crate) fn pct(v: f64) -> String {
    fmt_sig(100.0 * v, 4)
}

/// `name` with every character but ASCII letters and digits replaced by `_` (figure
/// ids name PNG files).
pub(crate) fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{file_safe, fmt_sig};

    #[test]
    fn table_numbers_keep_four_significant_digits() {
        assert_eq!(fmt_sig(20.0535, 4), "20.05");
        assert_eq!(fmt_sig(0.8223, 4), "0.8223");
        assert_eq!(fmt_sig(3.198458e-5, 4), "3.198e-5");
        assert_eq!(fmt_sig(-0.2154, 4), "-0.2154");
        assert_eq!(fmt_sig(0.0, 4), "0");
        assert_eq!(fmt_sig(f64::NAN, 4), "-");
    }

    #[test]
    fn names_become_file_safe_ids() {
        assert_eq!(file_safe("spindle_az"), "spindle_az");
        assert_eq!(file_safe("E-prime/1 (true)"), "E_prime_1__true_");
        assert_eq!(file_safe("Zé"), "Z_");
    }
}
