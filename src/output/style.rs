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

/// The colour of series `i` as an SVG/CSS hex colour, `#1f77b4`.
pub fn color_hex(i: usize) -> String {
    let (r, g, b) = color(i);
    format!("#{r:02x}{g:02x}{b:02x}")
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
    fn palette_colours_as_hex() {
        assert_eq!(color_hex(0), "#1f77b4");
        assert_eq!(color_hex(7), "#e377c2");
        assert_eq!(color_hex(10), color_hex(0));
    }
}
