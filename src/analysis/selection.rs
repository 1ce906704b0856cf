//! Which modes a solve computes ([`ModeSelection`]: all of them, the lowest, or those nearest a
//! whirl frequency), as written on the command line and in study files.

use num_complex::Complex64 as C64;

/// Which modes [`ModeSolver`](crate::analysis::linear::ModeSolver) computes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum ModeSelection {
    /// Every mode (dense eigen-solves, continued along a sweep).
    #[default]
    All,
    /// The `k` modes of lowest natural frequency `|λ|` (forward and backward whirls counted
    /// apart, all kinds together; rigid-body zeros aside), by shift-invert Krylov iteration
    /// near zero: `O(n · bandwidth²)` per factorization and `O(n k)` per iteration.
    Lowest(usize),
    /// The `count` modes whose whirl speed `λ` is nearest `frequency_rad_s` (on the real axis
    /// of `λ`: an undamped whirl at that frequency), by shift-invert Krylov iteration there.
    Nearest {
        /// Target whirl frequency, rad/s (negative for backward whirls).
        frequency_rad_s: f64,
        /// Modes wanted.
        count: usize,
    },
}

impl ModeSelection {
    /// The number of modes asked for (`None` for all).
    pub fn count(self) -> Option<usize> {
        match self {
            ModeSelection::All => None,
            ModeSelection::Lowest(k) => Some(k),
            ModeSelection::Nearest { count, .. } => Some(count),
        }
    }

    /// The eigenvalue `s` of `ẋ = A x` the selection is centred on: 0, or `i f`.
    pub(super) fn target(self) -> C64 {
        match self {
            ModeSelection::Nearest {
                frequency_rad_s, ..
            } => C64::new(0.0, frequency_rad_s),
            _ => C64::new(0.0, 0.0),
        }
    }

    /// Distance of a whirl speed `λ` from the selection's centre (the order of the selection).
    pub(super) fn distance(self, l: C64) -> f64 {
        match self {
            ModeSelection::Nearest {
                frequency_rad_s, ..
            } => (l - frequency_rad_s).norm(),
            _ => l.norm(),
        }
    }
}

impl std::fmt::Display for ModeSelection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModeSelection::All => write!(f, "all"),
            ModeSelection::Lowest(k) => write!(f, "lowest:{k}"),
            ModeSelection::Nearest {
                frequency_rad_s,
                count,
            } => write!(f, "nearest:{frequency_rad_s}:{count}"),
        }
    }
}

impl std::str::FromStr for ModeSelection {
    type Err = String;

    /// `all`, `lowest:K` or `nearest:F:K` (`K` modes, at least 1; `F` a whirl frequency in
    /// rad/s).
    fn from_str(text: &str) -> Result<Self, String> {
        let form = "expected `all`, `lowest:K` (the K modes of lowest natural frequency) or \
                    `nearest:F:K` (the K modes whose whirl speed is nearest F rad/s), K >= 1";
        let count = |k: &str| -> Result<usize, String> {
            match k.trim().parse::<usize>() {
                Ok(k) if k >= 1 => Ok(k),
                _ => Err(format!(
                    "`{text}`: the count `{k}` is not a whole number >= 1; {form}"
                )),
            }
        };
        let parts: Vec<&str> = text.trim().split(':').collect();
        match parts.as_slice() {
            ["all"] => Ok(ModeSelection::All),
            ["lowest", k] => Ok(ModeSelection::Lowest(count(k)?)),
            ["nearest", f, k] => {
                let f: f64 = f
                    .trim()
                    .parse()
                    .ok()
                    .filter(|f: &f64| f.is_finite())
                    .ok_or_else(|| {
                        format!("`{text}`: the frequency `{f}` is not a finite number; {form}")
                    })?;
                Ok(ModeSelection::Nearest {
                    frequency_rad_s: f,
                    count: count(k)?,
                })
            }
            _ => Err(format!("`{text}`: {form}")),
        }
    }
}
