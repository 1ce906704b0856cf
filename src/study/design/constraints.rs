//! What a design must meet besides its force budget: the constraints a designer states
//! ([`Constraints`]), the robust one over an uncertainty's samples ([`RobustCheck`]), and what a
//! design that misses one is told ([`Violation`]).

use crate::control::ControlSpec;
use serde::Serialize;

/// What a design must meet besides its force budget ([`super::DesignProblem::constraints`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Constraints {
    /// Least decay rate of every mode at every speed of the range, 1/s (0, the default: the
    /// loop is stable over the range).
    pub min_decay_rate_1_s: f64,
    /// Extra whole samples of delay every damper must tolerate (0: none): the modes the
    /// parameters reach stay stable with them.
    pub min_delay_margin_samples: usize,
    /// Extra delay every controller must tolerate, s, each rounding it up to whole samples of
    /// its own rate (0: none): the reached modes stay stable with it.
    pub min_delay_margin_s: f64,
    /// Every damper's actuators given this bandwidth (a first-order lag), Hz, the loop must
    /// stay stable over the range (`None`: no such constraint).
    pub actuator_bandwidth_hz: Option<f64>,
    /// The probability of meeting the decay constraint over the samples of an uncertainty
    /// (`None`: the nominal design only).
    pub robust: Option<RobustCheck>,
}

impl Default for Constraints {
    fn default() -> Self {
        Self {
            min_decay_rate_1_s: 0.0,
            min_delay_margin_samples: 0,
            min_delay_margin_s: 0.0,
            actuator_bandwidth_hz: None,
            robust: None,
        }
    }
}

/// A robust design's constraint: over the samples of an uncertainty (the base's fields drawn
/// as an uncertainty study draws them), the probability that a sample's loop keeps the decay
/// constraint at every speed must reach `min_probability`, judged as an uncertainty study
/// judges it: by the lower end of its confidence interval.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RobustCheck {
    /// Required share of the samples, in `(0, 1]`.
    pub min_probability: f64,
    /// How the samples are drawn (seed, distributions).
    pub sampling: crate::study::uncertainty::Sampling,
    /// Per sample (1, 2, …): the fields it sets in the configuration, as the design's builder
    /// takes them after the parameters and the disturbance.
    #[serde(skip)]
    pub samples: Vec<Vec<(String, f64)>>,
}

impl RobustCheck {
    /// The lower end of Wilson's interval (at the sampling's confidence) of the probability
    /// estimated from `met` of `n` samples: what must reach [`RobustCheck::min_probability`].
    pub fn lower_bound(&self, met: usize, n: usize) -> f64 {
        use statrs::distribution::ContinuousCDF;
        let z = statrs::distribution::Normal::standard()
            .inverse_cdf(0.5 + 0.5 * self.sampling.confidence);
        crate::study::uncertainty::wilson(met, n, z)[0]
    }
}

/// A constraint a design misses, and by how much.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Violation {
    /// The constraint's key (`min_decay_rate_1_s`, `min_delay_margin`,
    /// `actuator_bandwidth_hz`, `budget`, `required_probability`, `frozen_speeds`).
    pub constraint: String,
    /// What it asks, with units.
    pub required: String,
    /// What the design reaches, with units.
    pub achieved: String,
    /// By how much it misses, in the constraint's own unit.
    pub short_by: f64,
}

/// Weight of a unit of missing probability against a unit (1/s) of the other violations.
pub(super) const ROBUST_WEIGHT: f64 = 10.0;

/// The extra delay of each controller of `spec` (attitude first, then the dampers) that the
/// delay-margin constraints ask for, whole samples.
pub(super) fn delay_margin_samples(spec: &ControlSpec, c: &Constraints) -> Vec<usize> {
    let of = |rate_hz: f64| -> usize {
        if c.min_delay_margin_s > 0.0 {
            // a hair below a whole number of samples is that number
            (c.min_delay_margin_s * rate_hz * (1.0 - 1e-12)).ceil() as usize
        } else {
            0
        }
    };
    spec.attitude
        .iter()
        .map(|a| of(a.rate_hz))
        .chain(
            spec.dampers
                .iter()
                .map(|d| of(d.rate_hz).max(c.min_delay_margin_samples)),
        )
        .collect()
}

/// The delay-margin constraints in words.
pub(super) fn delay_margin_words(c: &Constraints) -> String {
    let mut w = Vec::new();
    if c.min_delay_margin_samples > 0 {
        w.push(format!(
            "{} extra samples of delay on every damper",
            c.min_delay_margin_samples
        ));
    }
    if c.min_delay_margin_s > 0.0 {
        w.push(format!(
            "{} s of extra delay on every controller (whole samples of its rate)",
            c.min_delay_margin_s
        ));
    }
    format!("the reached modes stable with {}", w.join(" and "))
}
