//! Uncertainty studies: the margins of a design over the scatter of its parameters.
//!
//! A study with a [`Sampling`] analyses the base design (point 0) and `samples` random designs
//! (points 1 ..= samples) whose parameters are drawn from their [`Distribution`]s. Sample `i`
//! takes the uniforms of stream `i` of a ChaCha8 generator keyed by the study's seed, one per
//! parameter in the order given, and turns each into a value by the inverse of its distribution
//! function: sample `i` is the same whatever the sharding of the study, the number of threads or
//! the machine. [`Summary::of`] reports, over the samples, the probability of meeting each
//! margin with its confidence interval (Wilson's score interval), histograms of the least decay
//! rate and of the instability threshold, the worst samples and the parameters the margins are
//! most sensitive to (Spearman's rank correlation).

use super::PointResult;
use rand::RngCore;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, LogNormal, Normal};

/// The distribution of one uncertain parameter.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "distribution", rename_all = "snake_case")]
pub enum Distribution {
    /// Normal, of mean `mean` and standard deviation `sd`.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        sd: f64,
    },
    /// The normal of mean `mean` and standard deviation `sd` kept between `min` and `max`
    /// (`None`: unbounded on that side).
    TruncatedNormal {
        /// Mean of the untruncated normal.
        mean: f64,
        /// Its standard deviation (> 0).
        sd: f64,
        /// Lower bound.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        min: Option<f64>,
        /// Upper bound.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max: Option<f64>,
    },
    /// Uniform between `min` and `max`.
    Uniform {
        /// Lower end.
        min: f64,
        /// Upper end.
        max: f64,
    },
    /// Log-normal of mean `mean` and standard deviation `sd` (of the value, not of its
    /// logarithm): always positive.
    LogNormal {
        /// Mean (> 0).
        mean: f64,
        /// Standard deviation (> 0).
        sd: f64,
    },
}

impl Distribution {
    /// Checks the parameters; the reason when they do not define a distribution.
    pub fn check(&self) -> Result<(), String> {
        let finite = |x: f64| x.is_finite();
        match *self {
            Distribution::Normal { mean, sd } | Distribution::LogNormal { mean, sd }
                if !(finite(mean) && finite(sd) && sd > 0.0) =>
            {
                Err("the mean must be finite and the standard deviation positive".into())
            }
            Distribution::LogNormal { mean, .. } if mean <= 0.0 => {
                Err("a log-normal value is positive: its mean must be > 0".into())
            }
            Distribution::TruncatedNormal { mean, sd, min, max } => {
                let (min, max) = bounds(min, max);
                if !(finite(mean) && finite(sd) && sd > 0.0) {
                    Err("the mean must be finite and the standard deviation positive".into())
                } else if min.is_nan() || max.is_nan() || min >= max {
                    Err("the bounds must satisfy min < max".into())
                } else {
                    let n = Normal::new(mean, sd).map_err(|e| e.to_string())?;
                    let mass = n.cdf(max) - n.cdf(min);
                    if mass < 1e-6 {
                        Err(format!(
                            "the bounds keep only {mass:.1e} of the normal's probability"
                        ))
                    } else {
                        Ok(())
                    }
                }
            }
            Distribution::Uniform { min, max } if !(finite(min) && finite(max) && min < max) => {
                Err("the ends must be finite with min < max".into())
            }
            _ => Ok(()),
        }
    }

    /// The value of probability `u` (0 < u < 1): the inverse of the distribution function.
    pub fn quantile(&self, u: f64) -> f64 {
        match *self {
            Distribution::Normal { mean, sd } => normal(mean, sd).inverse_cdf(u),
            Distribution::TruncatedNormal { mean, sd, min, max } => {
                let (min, max) = bounds(min, max);
                let n = normal(mean, sd);
                let (a, b) = (n.cdf(min), n.cdf(max));
                n.inverse_cdf(a + u * (b - a)).clamp(min, max)
            }
            Distribution::Uniform { min, max } => min + u * (max - min),
            Distribution::LogNormal { mean, sd } => {
                let (mu, sigma) = log_parameters(mean, sd);
                LogNormal::new(mu, sigma)
                    .map(|d| d.inverse_cdf(u))
                    .unwrap_or(f64::NAN)
            }
        }
    }

    /// The distribution's name as written in a study file.
    pub fn name(&self) -> &'static str {
        match self {
            Distribution::Normal { .. } => "normal",
            Distribution::TruncatedNormal { .. } => "truncated_normal",
            Distribution::Uniform { .. } => "uniform",
            Distribution::LogNormal { .. } => "lognormal",
        }
    }

    /// A short description: `normal(2000, sd 200)`.
    pub fn describe(&self) -> String {
        let g = |x: f64| format!("{x}");
        match *self {
            Distribution::Normal { mean, sd } => format!("normal(mean {}, sd {})", g(mean), g(sd)),
            Distribution::TruncatedNormal { mean, sd, min, max } => {
                let (min, max) = bounds(min, max);
                format!(
                    "normal(mean {}, sd {}) kept in [{}, {}]",
                    g(mean),
                    g(sd),
                    g(min),
                    g(max)
                )
            }
            Distribution::Uniform { min, max } => format!("uniform [{}, {}]", g(min), g(max)),
            Distribution::LogNormal { mean, sd } => {
                format!("lognormal(mean {}, sd {})", g(mean), g(sd))
            }
        }
    }
}

/// The bounds of a truncated normal, infinite where not given.
fn bounds(min: Option<f64>, max: Option<f64>) -> (f64, f64) {
    (
        min.unwrap_or(f64::NEG_INFINITY),
        max.unwrap_or(f64::INFINITY),
    )
}

/// The standard normal scaled (checked parameters give a valid distribution).
fn normal(mean: f64, sd: f64) -> Normal {
    Normal::new(mean, sd).unwrap_or_else(|_| Normal::standard())
}

/// The parameters (μ, σ) of the logarithm of a log-normal value of mean `mean` and standard
/// deviation `sd`.
fn log_parameters(mean: f64, sd: f64) -> (f64, f64) {
    let s2 = (1.0 + (sd / mean).powi(2)).ln();
    (mean.ln() - 0.5 * s2, s2.sqrt())
}

/// One uncertain parameter.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Parameter {
    /// Path of the field(s) in the base configuration (as in sweeps: every field it names takes
    /// the sampled value).
    pub path: String,
    /// Its distribution.
    #[serde(flatten)]
    pub distribution: Distribution,
    /// The sampled value is a factor on each field's base value (fields of different base
    /// values keep their ratios) instead of the value itself.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub scale: bool,
}

/// How an uncertainty study draws its samples and judges them.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Sampling {
    /// Number of random samples (points 1 ..= samples; point 0 is the base design).
    pub samples: usize,
    /// Seed of the generator.
    pub seed: u64,
    /// Confidence level of the probability intervals (e.g. 0.95).
    pub confidence: f64,
    /// Where given: the study passes when the lower end of the confidence interval of the
    /// probability of meeting every margin is at least this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub required_probability: Option<f64>,
    /// How many of the worst samples the report lists.
    pub worst: usize,
    /// The uncertain parameters.
    pub parameters: Vec<Parameter>,
    /// What re-runs one sample as a configuration of its own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rerun: Option<Rerun>,
}

/// Templates of a sample's own files: the base configuration with the sampled numbers written
/// in place, and a study of that one design.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Rerun {
    /// Text of the base configuration.
    pub base_text: String,
    /// The numbers of the parameters in `base_text`.
    pub places: Vec<Place>,
    /// The study file without its uncertainty tables, its `base` key reading
    /// `@BASE@`.
    pub study_text: String,
}

/// Where one number of a parameter is written in the base.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Place {
    /// The parameter (index in [`Sampling::parameters`]).
    pub parameter: usize,
    /// Byte range of the number in the base text.
    pub span: [usize; 2],
    /// A scaled parameter: the number's base value (the field becomes factor × base).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<f64>,
}

impl Place {
    /// The number written here for the parameter values `values`.
    pub fn value(&self, values: &[f64]) -> f64 {
        let v = values[self.parameter];
        self.base.map_or(v, |b| v * b)
    }
}

impl Rerun {
    /// The base text with `values` (one per parameter) written in place, under `header`
    /// (comment lines).
    pub(crate) fn config_text(&self, values: &[f64], header: &str) -> String {
        let edits = self
            .places
            .iter()
            .map(|pl| (pl.span[0]..pl.span[1], pl.value(values)))
            .collect();
        with_numbers(&self.base_text, edits, header)
    }

    /// The one-design study of base file `base` (a name beside it), titled after `sample`.
    pub(crate) fn study_text(&self, base: &str, sample: &str, header: &str) -> String {
        let mut out = String::new();
        for l in header.lines() {
            out.push_str("# ");
            out.push_str(l);
            out.push('\n');
        }
        out + &self
            .study_text
            .replace("@BASE@", base)
            .replace("@SAMPLE@", sample)
    }
}

/// `text` with the numbers at the byte ranges of `edits` replaced (each written as the number
/// it replaces is: an integer stays one), under `header` as comment lines.
pub(crate) fn with_numbers(
    text: &str,
    mut edits: Vec<(std::ops::Range<usize>, f64)>,
    header: &str,
) -> String {
    edits.sort_by_key(|(r, _)| std::cmp::Reverse(r.start));
    let mut t = text.to_string();
    for (r, v) in edits {
        let s = number_text(&text[r.clone()], v);
        t.replace_range(r, &s);
    }
    let mut out = String::new();
    for l in header.lines() {
        out.push_str("# ");
        out.push_str(l);
        out.push('\n');
    }
    out + &t
}

/// A number as TOML, an integer where the field holds one.
pub(crate) fn number_text(old: &str, v: f64) -> String {
    let integer = !old.contains(['.', 'e', 'E']) && !old.contains("inf") && !old.contains("nan");
    if integer && v.fract() == 0.0 {
        format!("{}", v as i64)
    } else {
        let s = format!("{v:?}");
        if s.contains(['.', 'e', 'i', 'n']) {
            s
        } else {
            format!("{s}.0")
        }
    }
}

impl Sampling {
    /// The uniforms of sample `i` (≥ 1), one per parameter, each in (0, 1).
    pub fn uniforms(&self, i: usize) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(i as u64);
        (0..self.parameters.len())
            .map(|_| ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64)
            .collect()
    }

    /// The parameter values of sample `i` (≥ 1), in the order of [`Sampling::parameters`].
    pub fn values(&self, i: usize) -> Vec<f64> {
        self.uniforms(i)
            .iter()
            .zip(&self.parameters)
            .map(|(&u, p)| p.distribution.quantile(u))
            .collect()
    }

    /// The base design's value of each parameter (1 for a factor; `None` where the fields it
    /// names differ or no base text is kept).
    pub(crate) fn base_values(&self) -> Vec<Option<f64>> {
        self.parameters
            .iter()
            .enumerate()
            .map(|(k, p)| {
                if p.scale {
                    return Some(1.0);
                }
                let r = self.rerun.as_ref()?;
                let mut v = r.places.iter().filter(|q| q.parameter == k).map(|q| {
                    r.base_text[q.span[0]..q.span[1]]
                        .trim()
                        .replace('_', "")
                        .parse::<f64>()
                        .ok()
                });
                let first = v.next()??;
                v.all(|x| x == Some(first)).then_some(first)
            })
            .collect()
    }

    /// The normal quantile of the confidence level (1.96 for 95 %).
    fn z(&self) -> f64 {
        Normal::standard().inverse_cdf(0.5 + 0.5 * self.confidence)
    }
}

/// A probability estimated from `met` of `n` samples, with its confidence interval.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Probability {
    /// What is met: a requirement's name, or `all` for every requirement at once.
    pub requirement: String,
    /// Samples meeting it.
    pub met: usize,
    /// Samples.
    pub samples: usize,
    /// `met / samples`.
    pub probability: f64,
    /// Wilson's score interval at the study's confidence.
    pub interval: [f64; 2],
}

/// Wilson's score interval of a proportion `k / n` for the normal quantile `z`.
pub(crate) fn wilson(k: usize, n: usize, z: f64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// A histogram: `counts[j]` values in `[edges[j], edges[j + 1])` (the last bin closed).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Histogram {
    /// Bin edges (one more than the bins).
    pub edges: Vec<f64>,
    /// Counts.
    pub counts: Vec<usize>,
}

impl Histogram {
    /// A histogram of `v` (finite values) with about √n bins (10 to 40) of round width.
    pub fn of(v: &[f64]) -> Histogram {
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        if v.is_empty() {
            return Histogram {
                edges: vec![0.0, 1.0],
                counts: vec![0],
            };
        }
        let bins = ((v.len() as f64).sqrt().round() as usize).clamp(10, 40);
        let span = if hi > lo {
            hi - lo
        } else {
            lo.abs().max(1e-12) * 1e-3
        };
        let raw = span / bins as f64;
        let mag = 10f64.powf(raw.log10().floor());
        let width = [1.0, 2.0, 2.5, 5.0, 10.0]
            .iter()
            .map(|m| m * mag)
            .find(|w| *w >= raw)
            .unwrap_or(10.0 * mag);
        let start = (lo / width).floor() * width;
        let n = (((hi - start) / width).floor() as usize + 1).max(1);
        let edges: Vec<f64> = (0..=n)
            .map(|j| super::round_sig(start + j as f64 * width))
            .collect();
        let mut counts = vec![0; n];
        for &x in v {
            let j = (((x - start) / width).floor() as usize).min(n - 1);
            counts[j] += 1;
        }
        Histogram { edges, counts }
    }
}

/// Statistics of one result over the samples.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Spread {
    /// Samples with a value (the threshold: those with one in the speed range).
    pub count: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation (n − 1).
    pub sd: f64,
    /// Smallest value.
    pub min: f64,
    /// 5th, 50th and 95th percentiles.
    pub percentiles_5_50_95: [f64; 3],
    /// Largest value.
    pub max: f64,
    /// Histogram.
    pub histogram: Histogram,
}

impl Spread {
    fn of(v: &[f64]) -> Option<Spread> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = if v.len() > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        // percentiles by linear interpolation between order statistics
        let q = |p: f64| {
            let h = p * (s.len() - 1) as f64;
            let (a, f) = (h.floor() as usize, h - h.floor());
            s[a] + f * (s[(a + 1).min(s.len() - 1)] - s[a])
        };
        Some(Spread {
            count: v.len(),
            mean,
            sd,
            min: s[0],
            percentiles_5_50_95: [q(0.05), q(0.5), q(0.95)],
            max: s[s.len() - 1],
            histogram: Histogram::of(v),
        })
    }
}

/// One of the worst samples.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Worst {
    /// Point index (= sample number).
    pub index: usize,
    /// Parameter values (path, value).
    pub params: Vec<(String, f64)>,
    /// Least decay rate at the operating speed, 1/s.
    pub min_decay_rate_1_s: f64,
    /// Lowest instability threshold, rad/s (none in the speed range: `None`).
    pub threshold_rad_s: Option<f64>,
    /// Requirements it fails.
    pub fails: Vec<String>,
    /// Its configuration, re-runnable on its own (a file of the report folder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<String>,
}

/// How strongly the margins follow one parameter.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Sensitivity {
    /// Parameter path.
    pub path: String,
    /// Spearman's rank correlation with the least decay rate at the operating speed.
    pub least_decay_rate: Option<f64>,
    /// Spearman's rank correlation with the lowest instability threshold (samples with one).
    pub threshold: Option<f64>,
}

/// The uncertainty part of a report.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    /// Number of samples.
    pub samples: usize,
    /// Confidence level of the intervals.
    pub confidence: f64,
    /// Probability of meeting each requirement, and all of them (`all`, first).
    pub probabilities: Vec<Probability>,
    /// The least decay rate at the operating speed over the samples.
    pub least_decay_rate_1_s: Option<Spread>,
    /// The lowest instability threshold over the samples that have one in the speed range.
    pub threshold_rad_s: Option<Spread>,
    /// Samples with no instability threshold in the speed range.
    pub without_threshold: usize,
    /// The worst samples: least decay rate first (the failing ones before the others).
    pub worst: Vec<Worst>,
    /// Sensitivities, strongest first.
    pub sensitivities: Vec<Sensitivity>,
}

/// Ranks of `v` (1-based, ties given their mean rank).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut j = 0;
    while j < idx.len() {
        let mut k = j;
        while k + 1 < idx.len() && v[idx[k + 1]] == v[idx[j]] {
            k += 1;
        }
        let mean = (j + k) as f64 / 2.0 + 1.0;
        for &i in &idx[j..=k] {
            r[i] = mean;
        }
        j = k + 1;
    }
    r
}

/// Spearman's rank correlation of two series of equal length (`None` with fewer than 3 pairs or
/// a constant series).
pub(crate) fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() < 3 || x.len() != y.len() {
        return None;
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}

impl Summary {
    /// The summary of the samples among `points` (those of index ≥ 1).
    pub fn of(s: &Sampling, points: &[PointResult]) -> Summary {
        let samples: Vec<&PointResult> = points.iter().filter(|p| p.index >= 1).collect();
        let n = samples.len();
        let z = s.z();
        let mut names: Vec<String> = Vec::new();
        for p in &samples {
            for c in &p.margins.checks {
                if !names.contains(&c.0) {
                    names.push(c.0.clone());
                }
            }
        }
        let prob = |name: &str, met: usize| Probability {
            requirement: name.into(),
            met,
            samples: n,
            probability: if n > 0 { met as f64 / n as f64 } else { 0.0 },
            interval: wilson(met, n, z),
        };
        let mut probabilities = Vec::new();
        if !names.is_empty() {
            probabilities.push(prob(
                "all",
                samples.iter().filter(|p| p.margins.pass).count(),
            ));
        }
        for name in &names {
            let met = samples
                .iter()
                .filter(|p| p.margins.checks.iter().any(|c| &c.0 == name && c.3))
                .count();
            probabilities.push(prob(name, met));
        }
        let decay: Vec<f64> = samples
            .iter()
            .map(|p| p.margins.min_decay_rate_1_s)
            .filter(|x| x.is_finite())
            .collect();
        let thresholds: Vec<f64> = samples
            .iter()
            .filter_map(|p| p.margins.threshold_rad_s)
            .collect();
        let mut order: Vec<&PointResult> = samples.clone();
        order.sort_by(|a, b| {
            a.margins
                .pass
                .cmp(&b.margins.pass)
                .then(
                    a.margins
                        .min_decay_rate_1_s
                        .total_cmp(&b.margins.min_decay_rate_1_s),
                )
                .then(a.index.cmp(&b.index))
        });
        let worst = order
            .iter()
            .take(s.worst)
            .map(|p| Worst {
                index: p.index,
                params: p.params.clone(),
                min_decay_rate_1_s: p.margins.min_decay_rate_1_s,
                threshold_rad_s: p.margins.threshold_rad_s,
                fails: p
                    .margins
                    .checks
                    .iter()
                    .filter(|c| !c.3)
                    .map(|c| c.0.clone())
                    .collect(),
                config: s
                    .rerun
                    .as_ref()
                    .map(|_| format!("worst/{}.study.toml", sample_name(p.index))),
            })
            .collect();
        let mut sensitivities: Vec<Sensitivity> = s
            .parameters
            .iter()
            .enumerate()
            .map(|(k, par)| {
                let (x, y): (Vec<f64>, Vec<f64>) = samples
                    .iter()
                    .filter(|p| p.margins.min_decay_rate_1_s.is_finite())
                    .map(|p| (p.params[k].1, p.margins.min_decay_rate_1_s))
                    .unzip();
                let (xt, yt): (Vec<f64>, Vec<f64>) = samples
                    .iter()
                    .filter_map(|p| p.margins.threshold_rad_s.map(|t| (p.params[k].1, t)))
                    .unzip();
                Sensitivity {
                    path: par.path.clone(),
                    least_decay_rate: spearman(&x, &y),
                    threshold: spearman(&xt, &yt),
                }
            })
            .collect();
        let strength = |s: &Sensitivity| {
            s.least_decay_rate
                .unwrap_or(0.0)
                .abs()
                .max(s.threshold.unwrap_or(0.0).abs())
        };
        sensitivities.sort_by(|a, b| strength(b).total_cmp(&strength(a)));
        Summary {
            samples: n,
            confidence: s.confidence,
            probabilities,
            least_decay_rate_1_s: Spread::of(&decay),
            without_threshold: n - thresholds.len(),
            threshold_rad_s: Spread::of(&thresholds),
            worst,
            sensitivities,
        }
    }

    /// Whether the study passes: the lower end of the interval of `all` reaches the required
    /// probability where one is given, else every sample meets every requirement.
    pub fn pass(&self, s: &Sampling) -> bool {
        let all = self.probabilities.first();
        match (s.required_probability, all) {
            (_, None) => true,
            (Some(q), Some(a)) => a.interval[0] >= q,
            (None, Some(a)) => a.met == a.samples,
        }
    }
}

/// The file stem of sample `i`'s own configuration: `sample_00017`.
pub(crate) fn sample_name(i: usize) -> String {
    format!("sample_{i:05}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_of_known_cases() {
        // 50 of 100 at 95 %: 0.5 -+ 0.0961 (closed form of the score interval)
        let [a, b] = wilson(50, 100, 1.959963984540054);
        assert!((a - 0.403832).abs() < 1e-6 && (b - 0.596168).abs() < 1e-6);
        // none met: the interval starts at 0 and is not empty
        let [a, b] = wilson(0, 20, 1.959963984540054);
        assert!(a == 0.0 && b > 0.1 && b < 0.2);
    }

    #[test]
    fn quantiles_invert_the_distribution_functions() {
        let d = Distribution::TruncatedNormal {
            mean: 1.0,
            sd: 2.0,
            min: Some(0.0),
            max: None,
        };
        // as a study folder keeps it: it reads back
        let json = serde_json::to_string(&d).unwrap();
        assert_eq!(serde_json::from_str::<Distribution>(&json).unwrap(), d);
        for u in [1e-9, 0.1, 0.5, 0.9, 1.0 - 1e-9] {
            assert!(d.quantile(u) >= 0.0);
        }
        let l = Distribution::LogNormal { mean: 3.0, sd: 1.5 };
        let (mu, s) = log_parameters(3.0, 1.5);
        // the median of a log-normal is exp(mu); its mean exp(mu + s^2/2) = 3
        assert!((l.quantile(0.5) - mu.exp()).abs() < 1e-12);
        assert!(((mu + 0.5 * s * s).exp() - 3.0).abs() < 1e-12);
        let n = Distribution::Normal {
            mean: 10.0,
            sd: 2.0,
        };
        assert!((n.quantile(0.8413447460685429) - 12.0).abs() < 1e-9);
    }

    #[test]
    fn samples_are_streams_of_the_seed() {
        let s = Sampling {
            samples: 10,
            seed: 7,
            confidence: 0.95,
            required_probability: None,
            worst: 3,
            parameters: vec![
                Parameter {
                    path: "a".into(),
                    distribution: Distribution::Uniform { min: 0.0, max: 1.0 },
                    scale: false,
                };
                3
            ],
            rerun: None,
        };
        assert_eq!(s.values(4), s.values(4));
        assert_ne!(s.values(4), s.values(5));
        assert!(s.uniforms(9).iter().all(|&u| u > 0.0 && u < 1.0));
    }

    #[test]
    fn spearman_of_monotone_and_reversed_series() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let y = [1.0, 8.0, 27.0, 64.0, 125.0];
        assert!((spearman(&x, &y).unwrap() - 1.0).abs() < 1e-12);
        let r: Vec<f64> = y.iter().rev().copied().collect();
        assert!((spearman(&x, &r).unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(spearman(&x, &[2.0; 5]), None);
    }

    #[test]
    fn histogram_counts_every_value_once() {
        let v: Vec<f64> = (0..1000).map(|i| (i as f64 * 0.37).sin()).collect();
        let h = Histogram::of(&v);
        assert_eq!(h.counts.iter().sum::<usize>(), v.len());
        assert_eq!(h.edges.len(), h.counts.len() + 1);
        assert!(h.edges[0] <= -0.99 && *h.edges.last().unwrap() >= 0.99);
    }
}
