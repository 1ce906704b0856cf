//! The look shared by every figure, SVG (plotters) and inline HTML: one colour palette and one
//! axis tick formatter.

/// Series colours, in order (the Tableau 10 palette as RGB).
pub const PALETTE: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (148, 103, 189),
    (255, 127, 14),
    (23, 190, 207),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
];

/// The colour of series `i` (the palette repeats).
pub fn color(i: usize) -> (u8, u8, u8) {
    PALETTE[i % PALETTE.len()]
}

/// An axis tick label for the value `v` on the axis `[lo, hi]`: `0` at zero; plain decimals,
/// as many as a tick spacing of a twentieth of the span needs, when the axis lies within
/// 1e-3..1e5 in magnitude; otherwise scientific, with the mantissa's trailing zeros dropped
/// (`5e-5`, `1.5e-5`).
pub fn tick_label(v: f64, lo: f64, hi: f64) -> String {
    let span = (hi - lo).abs();
    if v.abs() <= 1e-9 * span || v == 0.0 {
        return "0".to_string();
    }
    let m = lo.abs().max(hi.abs());
    if (1e-3..1e5).contains(&m) && span > 0.0 {
        let decimals = (-(span / 20.0).log10()).ceil().clamp(0.0, 6.0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{v:.3e}");
        match s.split_once('e') {
            Some((mant, exp)) if mant.contains('.') => {
                let mant = mant.trim_end_matches('0').trim_end_matches('.');
                format!("{mant}e{exp}")
            }
            _ => s,
        }
    }
}

/// `v` to `n` significant digits as an engineer writes it: plain decimals for magnitudes in
/// 1e-3..1e6 (`-10.73`, `0.0273`, `16.1616`), scientific otherwise (`2.73e-4`); trailing zeros
/// kept only as far as the digits are significant.
pub fn sig(v: f64, n: usize) -> String {
    if !v.is_finite() {
        return if v.is_nan() {
            "-".into()
        } else if v > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    if v == 0.0 {
        return "0".into();
    }
    let n = n.max(1);
    let e = v.abs().log10().floor() as i32;
    if (-3..6).contains(&e) {
        let decimals = (n as i32 - 1 - e).max(0) as usize;
        // rounding may carry into a new digit (9.996 -> 10.00): one decimal fewer then
        let s = format!("{v:.decimals$}");
        let r: f64 = s.parse().unwrap_or(v);
        if r != 0.0 && (r.abs().log10().floor() as i32) > e && decimals > 0 {
            let d = decimals - 1;
            format!("{v:.d$}")
        } else {
            s
        }
    } else {
        let m = n - 1;
        format!("{v:.m$e}")
    }
}

/// A value as given (a speed of the grid, an operating speed): its shortest form where that has
/// at most 6 significant digits (`40`, `0.5`, `1500`), else [`sig`] to 6.
pub fn plain(v: f64) -> String {
    if !v.is_finite() {
        return sig(v, 6);
    }
    // the shortest scientific form holds the significant digits: `1e9`, `1.6161616e1`
    let e = format!("{v:e}");
    let mantissa = e.split('e').next().unwrap_or("");
    let digits = mantissa.chars().filter(|c| c.is_ascii_digit()).count();
    if digits > 6 {
        sig(v, 6)
    } else if v == 0.0 || (1e-3..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        e
    }
}

/// The threshold-to-operating ratio as it is known: to 4 digits for a located threshold
/// (`ratio`), the interval of a bracketed one (`1.58-1.62`, `<= 0.2` when unstable from the
/// lowest speed), `-` without a threshold.
pub fn ratio_text(ratio: Option<f64>, bracket: Option<[f64; 2]>, operating: f64) -> String {
    match (ratio, bracket) {
        (Some(x), None) => sig(x, 4),
        (Some(_), Some([a, b])) if a == b => format!("<= {}", sig(a / operating, 3)),
        (Some(_), Some([a, b])) => {
            format!("{}-{}", sig(a / operating, 3), sig(b / operating, 3))
        }
        (None, _) => "-".into(),
    }
}

/// The decimals a value bracketed by grid speeds `spacing` apart supports: the last printed
/// digit's unit is at most the spacing (`0.404` → 1, `10` → 0).
pub(crate) fn grid_decimals(spacing: f64) -> usize {
    if spacing > 0.0 && spacing.is_finite() {
        (-spacing.log10()).ceil().clamp(0.0, 12.0) as usize
    } else {
        0
    }
}

/// A threshold speed as it is known: a located one to 6 significant digits (`16.1616 rad/s`);
/// one only bracketed by the grid as the interval, to the digits the grid supports (`onset
/// between 15.8 and 16.2 rad/s`, or `unstable from the lowest speed, 0 rad/s`).
pub fn threshold_text(speed_rad_s: f64, bracket: Option<[f64; 2]>) -> String {
    match bracket {
        None => format!("{} rad/s", sig(speed_rad_s, 6)),
        Some([a, b]) if a == b => {
            format!("unstable from the lowest speed, {} rad/s", plain(a))
        }
        Some([a, b]) => {
            let d = grid_decimals(b - a);
            format!("onset between {a:.d$} and {b:.d$} rad/s")
        }
    }
}

/// A probability as a percentage to 3 significant digits: `18.4 %`.
pub fn percent(p: f64) -> String {
    format!("{} %", sig(100.0 * p, 3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        // a log10 axis from -18 to 0
        assert_eq!(tick_label(-2.0, -18.0, 0.0), "-2");
        assert_eq!(tick_label(-10.0, -18.0, 0.0), "-10");
        assert_eq!(tick_label(0.0, -18.0, 0.0), "0");
        // decimals as the spacing needs
        assert_eq!(tick_label(0.25, 0.0, 1.0), "0.25");
        assert_eq!(tick_label(0.2, 0.0, 1.0), "0.2");
        assert_eq!(tick_label(1500.0, 0.0, 3000.0), "1500");
        // small and large magnitudes in scientific form, without trailing zeros
        assert_eq!(tick_label(5e-5, -5e-5, 5e-5), "5e-5");
        assert_eq!(tick_label(-1.5e-5, -5e-5, 5e-5), "-1.5e-5");
        assert_eq!(tick_label(2.5e6, 0.0, 1e7), "2.5e6");
        // a value at rounding noise of zero on the axis is zero
        assert_eq!(tick_label(1e-20, -1.0, 1.0), "0");
    }

    #[test]
    fn significant_digits_as_an_engineer_writes_them() {
        assert_eq!(sig(-10.7264, 4), "-10.73");
        assert_eq!(sig(16.16161616, 6), "16.1616");
        assert_eq!(sig(2.7332e-4, 3), "2.73e-4");
        assert_eq!(sig(0.0273, 3), "0.0273");
        assert_eq!(sig(9.9996, 4), "10.00");
        assert_eq!(sig(1234567.0, 3), "1.23e6");
        assert_eq!(sig(0.0, 3), "0");
        assert_eq!(plain(40.0), "40");
        assert_eq!(plain(0.5), "0.5");
        assert_eq!(plain(16.161616161616), "16.1616");
        assert_eq!(plain(1e9), "1e9");
        assert_eq!(plain(2.5e-5), "2.5e-5");
    }

    #[test]
    fn unresolved_thresholds_keep_to_the_grid() {
        assert_eq!(threshold_text(16.16161616, None), "16.1616 rad/s");
        assert_eq!(
            threshold_text(16.1616, Some([15.7576, 16.1616])),
            "onset between 15.8 and 16.2 rad/s"
        );
        assert_eq!(
            threshold_text(350.0, Some([340.0, 350.0])),
            "onset between 340 and 350 rad/s"
        );
        assert_eq!(grid_decimals(0.404), 1);
        assert_eq!(grid_decimals(10.0), 0);
    }
}
