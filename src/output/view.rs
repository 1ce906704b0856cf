//! What the report's diagrams show, decided once for the interactive page and the static
//! figures: the frequency range of interest, the decay-rate focus, which branches are heavily
//! damped ([`View`]), one diagram per distinct plant ([`plant_groups`]); and the escaping of the
//! text both write.

use crate::analysis::campbell::Campbell;
use crate::study::Report;

/// At most this many distinct plants get diagrams (every point is in report.json and
/// modes.csv).
pub const MAX_PLANTS: usize = 24;

/// Branches whose damping ratio exceeds this at every speed (and that never turn unstable) are
/// heavily damped: drawn faint in the Campbell diagram and apart from the decay-rate focus.
pub const HEAVY_ZETA: f64 = 0.3;

/// `s` escaped for HTML text and attributes (and SVG).
pub(super) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The top of the frequency range of interest: as the study says, or 1.5 × the highest
/// excitation order × the top speed (no excitation in the range reaches above).
pub(crate) fn frequency_max(r: &Report) -> f64 {
    r.study.frequency_max_rad_s.unwrap_or_else(|| {
        let k = r
            .study
            .orders
            .iter()
            .map(|k| k.abs())
            .fold(1.0_f64, f64::max);
        1.5 * k
            * r.study
                .speeds_rad_s
                .last()
                .copied()
                .unwrap_or(1.0)
                .max(1e-9)
    })
}

/// How one branch is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BranchView {
    /// Some whirl speed of the branch lies in the frequency range of interest.
    pub in_band: bool,
    /// The branch is in the decay-rate focus: lightly damped (damping ratio at most
    /// [`HEAVY_ZETA`] somewhere) and in the frequency range, or unstable somewhere.
    pub focus: bool,
}

/// What the diagrams of one set of branches show.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// Per branch.
    pub branches: Vec<BranchView>,
    /// The decay-rate axis: the focus branches' range, padded, always with zero in it.
    pub decay_range: [f64; 2],
}

impl View {
    /// The view of branches given as (frequencies, decay rates) with the frequency range of
    /// interest `[0, f_max]`.
    pub fn of<'a>(branches: impl Iterator<Item = (&'a [f64], &'a [f64])>, f_max: f64) -> Self {
        let (mut lo, mut hi) = (0.0_f64, f64::NEG_INFINITY);
        let views = branches
            .map(|(f, d)| {
                let in_band = f.iter().any(|f| f.abs() <= f_max);
                let light = f
                    .iter()
                    .zip(d)
                    .any(|(f, d)| *d / f.hypot(*d) <= HEAVY_ZETA || *d <= 0.0);
                let unstable = d.iter().any(|d| *d < 0.0);
                let focus = (in_band && light) || unstable;
                if focus {
                    for &x in d.iter().filter(|x| x.is_finite()) {
                        lo = lo.min(x);
                        hi = hi.max(x);
                    }
                }
                BranchView { in_band, focus }
            })
            .collect();
        if !hi.is_finite() || hi <= 0.0 {
            hi = (0.2 * lo.abs()).max(1.0);
        }
        let pad = 0.05 * (hi - lo);
        Self {
            branches: views,
            decay_range: [lo - pad, hi + pad],
        }
    }

    /// The view of an open-loop Campbell diagram.
    pub(crate) fn of_campbell(c: &Campbell, f_max: f64) -> Self {
        Self::of(
            c.branches
                .iter()
                .map(|b| (b.frequency_rad_s.as_slice(), b.decay_rate_1_s.as_slice())),
            f_max,
        )
    }
}

/// The points of `r` grouped by plant: points whose open-loop results are the same (a sweep of
/// the controller only) share one open-loop diagram. At most [`MAX_PLANTS`] groups (the points
/// of further plants are not drawn).
pub fn plant_groups(r: &Report) -> Vec<Vec<usize>> {
    if r.uncertainty.is_some() {
        // an uncertainty study draws the base design; its samples keep no diagrams
        return vec![vec![0]];
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, p) in r.points.iter().enumerate() {
        let same = groups.iter().position(|g| {
            let q = &r.points[g[0]];
            q.campbell == p.campbell && q.undamped_critical == p.undamped_critical
        });
        match same {
            Some(k) => groups[k].push(i),
            None if groups.len() < MAX_PLANTS => groups.push(vec![i]),
            None => {}
        }
    }
    groups
}
