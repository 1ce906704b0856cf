//! Numbers in exponent form to a fixed number of digits, exactly as Rust's `{:.N$e}` writes
//! them and several times faster: from the shortest digits that read back to the number
//! (`ryu`), which decide the rounding (to at most 15 significant digits of a normal number)
//! except at one kind of tie, left to the standard library.
//! Why the shortest digits decide it: the decimals that read back to `v` form an interval
//! around `v` holding its shortest digits `s`; a rounding boundary `b` (N + 2 digits ending
//! in 5) strictly between `v` and `s` would be in it and shorter than `s`, which is the
//! shortest. So `v` and `s` round alike unless `s` is `b` itself (N + 2 digits ending in 5).

use std::fmt;

/// `v` as `format!("{v:.prec$e}")` writes it (finite or not), on the stack.
#[derive(Clone, Copy)]
pub(crate) struct Exp {
    buf: [u8; 40],
    len: usize,
}

impl Exp {
    /// The text.
    pub(crate) fn as_str(&self) -> &str {
        // only ASCII is written into the buffer
        std::str::from_utf8(&self.buf[..self.len]).unwrap_or("")
    }
}

impl fmt::Display for Exp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `v`'s rounding to `prec + 1` significant digits: whether negative, the digits (most
/// significant first, ASCII), how many, the decimal exponent of the first, and whether the
/// shortest digits of `v` are as many or fewer (the rounding is `v` itself); `None` where the
/// standard library decides (zero, subnormal, non-finite, a tie of the shortest digits, more
/// than 15 digits asked for).
#[allow(clippy::type_complexity)]
fn rounded(v: f64, prec: usize) -> Option<(bool, [u8; 18], usize, i32, bool)> {
    // shortest digits padded with zeros are the rounding only where they are within half a unit
    // of the last digit asked for: at most 15 significant digits of a normal number (its gap to
    // the next is at most 2.2e-16 of it); subnormals, zero and non-finite numbers left to std
    if !v.is_normal() || prec > 14 {
        return None;
    }
    let mut rb = ryu::Buffer::new();
    let s = rb.format_finite(v.abs());
    let (mant, e10) = match s.split_once('e') {
        Some((m, e)) => (m, e.parse::<i32>().ok()?),
        None => (s, 0),
    };
    let (int, frac) = mant.split_once('.').unwrap_or((mant, ""));
    let mut all = [0u8; 40];
    let mut n = 0;
    for &c in int.as_bytes().iter().chain(frac.as_bytes()) {
        if n == all.len() {
            return None;
        }
        all[n] = c;
        n += 1;
    }
    let lead = all[..n].iter().take_while(|&&c| c == b'0').count();
    let mut digits = &all[lead..n];
    while let [rest @ .., b'0'] = digits {
        digits = rest;
    }
    // 0.d1d2... × 10^(int.len() - lead + e10): d1 at the power below
    let mut exp = int.len() as i32 - lead as i32 + e10 - 1;
    let want = prec + 1;
    let mut out = [b'0'; 18];
    let exact = digits.len() <= want;
    if exact {
        out[..digits.len()].copy_from_slice(digits);
    } else {
        if digits.len() == want + 1 && digits[want] == b'5' {
            return None;
        }
        out[..want].copy_from_slice(&digits[..want]);
        if digits[want] >= b'5' {
            let mut i = want;
            loop {
                if i == 0 {
                    // 9.99… rounded up: 1.00… at the next power
                    out[0] = b'1';
                    exp += 1;
                    break;
                }
                i -= 1;
                if out[i] == b'9' {
                    out[i] = b'0';
                } else {
                    out[i] += 1;
                    break;
                }
            }
        }
    }
    Some((v < 0.0, out, want, exp, exact))
}

/// `v` as `format!("{v:.prec$e}")` writes it.
pub(crate) fn exp(v: f64, prec: usize) -> Exp {
    let mut e = Exp {
        buf: [0; 40],
        len: 0,
    };
    let Some((neg, digits, n, x, _)) = rounded(v, prec) else {
        use std::io::Write;
        let mut w = &mut e.buf[..];
        let room = w.len();
        if write!(w, "{v:.prec$e}").is_ok() {
            let left = w.len();
            e.len = room - left;
        }
        return e;
    };
    let mut put = |c: u8| {
        e.buf[e.len] = c;
        e.len += 1;
    };
    if neg {
        put(b'-');
    }
    put(digits[0]);
    if n > 1 {
        put(b'.');
        for &d in &digits[1..n] {
            put(d);
        }
    }
    put(b'e');
    let mut ib = itoa_i32(x);
    for &c in ib.bytes() {
        put(c);
    }
    e
}

/// `v` rounded to `prec + 1` significant digits and read back, as
/// `format!("{v:.prec$e}").parse()` gives it (`v` itself where its shortest digits are fewer).
pub(crate) fn round_digits(v: f64, prec: usize) -> f64 {
    match rounded(v, prec) {
        Some((.., true)) => v,
        _ => exp(v, prec).as_str().parse().unwrap_or(v),
    }
}

/// Decimal text of a small integer.
struct Int {
    buf: [u8; 12],
    start: usize,
}

impl Int {
    fn bytes(&mut self) -> &[u8] {
        &self.buf[self.start..]
    }
}

fn itoa_i32(x: i32) -> Int {
    let mut b = Int {
        buf: [0; 12],
        start: 12,
    };
    let mut u = x.unsigned_abs();
    loop {
        b.start -= 1;
        b.buf[b.start] = b'0' + (u % 10) as u8;
        u /= 10;
        if u == 0 {
            break;
        }
    }
    if x < 0 {
        b.start -= 1;
        b.buf[b.start] = b'-';
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn check(v: f64) {
        for prec in [0, 1, 2, 5, 6, 8, 9, 12, 14, 15, 16] {
            let want = format!("{v:.prec$e}");
            assert_eq!(exp(v, prec).as_str(), want, "{v:e} to {prec}");
            let r: f64 = want.parse().unwrap();
            let got = round_digits(v, prec);
            assert!(
                got == r || (got.is_nan() && r.is_nan()),
                "{v:e}: {got} != {r}"
            );
        }
    }

    #[test]
    fn exponent_form_is_that_of_the_standard_library() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200_000 {
            // every bit pattern: all exponents, subnormals, NaN and infinities
            check(f64::from_bits(rng.gen()));
            // numbers of a few digits and their neighbours: the ties and the carries
            let d: u32 = rng.gen_range(1..=18);
            let m: u64 = rng.gen_range(1..10u64.pow(d.min(15)));
            let v = m as f64 * 10f64.powi(rng.gen_range(-30..30));
            let (up, down) = (
                f64::from_bits(v.to_bits() + 1),
                f64::from_bits(v.to_bits() - 1),
            );
            for w in [v, up, down, -v] {
                check(w);
            }
        }
        for v in [
            0.0,
            -0.0,
            0.125,
            0.5,
            2.5,
            9.5,
            9.9999999995,
            1e-300,
            5e-324,
            1.7976931348623157e308,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            999.9995,
            0.1,
            1.0 / 3.0,
        ] {
            check(v);
        }
    }
}
