//! Work budgets: what a run or an analysis will cost (output samples, integration steps,
//! memory), estimated before it starts and refused, with the estimate and the limit it exceeds
//! ([`BudgetError::limit`]), when it exceeds a limit: never an allocation abort, never minutes
//! of silence. The command line names the option that raises each limit when it prints the
//! error.

use thiserror::Error;

/// Limits on the work one command may start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Budget {
    /// Most output samples (rows of a time history) one run may write.
    pub max_samples: u64,
    /// Most integration steps (or controller steps) one run may take, estimated.
    pub max_steps: u64,
    /// Most memory one dense solve or one time history may take, bytes.
    pub max_memory_bytes: u64,
}

impl Default for Budget {
    fn default() -> Self {
        Self {
            max_samples: 10_000_000,
            max_steps: 2_000_000,
            max_memory_bytes: 4 << 30,
        }
    }
}

/// The limit of a [`Budget`] that refused a piece of work.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// [`Budget::max_samples`]: the rows of a time history.
    Samples,
    /// [`Budget::max_steps`]: the integration or controller steps of a run.
    Steps,
    /// [`Budget::max_memory_bytes`], of a run's time history.
    RunMemory,
    /// [`Budget::max_memory_bytes`], of a dense eigen-analysis.
    AnalysisMemory,
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Limit::Samples => "the sample limit",
            Limit::Steps => "the step limit",
            Limit::RunMemory | Limit::AnalysisMemory => "the memory limit",
        })
    }
}

/// A piece of work refused by its budget: the estimate and the limit it exceeds.
#[derive(Debug, Error, PartialEq)]
pub enum BudgetError {
    /// Too many output samples ([`Limit::Samples`]).
    #[error(
        "the run would write {samples:.3e} samples ({duration_s} s sampled every {dt_s} s), more \
         than {} of {max}",
        Limit::Samples
    )]
    Samples {
        /// Estimated samples.
        samples: f64,
        /// Simulated time, s.
        duration_s: f64,
        /// Sampling interval, s.
        dt_s: f64,
        /// The limit.
        max: u64,
    },
    /// Too many integration or controller steps ([`Limit::Steps`]).
    #[error(
        "the run needs about {steps:.3e} steps ({why}), more than {} of {max}",
        Limit::Steps
    )]
    Steps {
        /// Estimated steps.
        steps: f64,
        /// Where the estimate comes from.
        why: String,
        /// The limit.
        max: u64,
    },
    /// Too much memory ([`Limit::RunMemory`] or [`Limit::AnalysisMemory`]).
    #[error(
        "{what} needs about {gib:.3} GiB of memory, more than {limit} of {max_gib:.3} GiB{note}"
    )]
    Memory {
        /// Which memory limit: of a time history or of an eigen-analysis.
        limit: Limit,
        /// What needs it.
        what: String,
        /// Estimate, GiB.
        gib: f64,
        /// The limit, GiB.
        max_gib: f64,
        /// What else the estimate says (empty, or a clause in parentheses after a space).
        note: String,
    },
}

impl BudgetError {
    /// The limit the work exceeds.
    pub fn limit(&self) -> Limit {
        match self {
            BudgetError::Samples { .. } => Limit::Samples,
            BudgetError::Steps { .. } => Limit::Steps,
            BudgetError::Memory { limit, .. } => *limit,
        }
    }
}

/// At least this many steps per period of the fastest motion (an eighth-order method at any
/// useful tolerance takes more): the step estimate is a lower bound of the work.
pub const STEPS_PER_PERIOD: f64 = 8.0;

/// Bytes per state component of one stored sample (the state, then its CSV text).
const BYTES_PER_SAMPLE_VALUE: f64 = 8.0 + 24.0;

/// Bytes per entry of an `n × n` matrix in a dense eigen-analysis (the real matrix, its Schur
/// form and workspace, the complex eigenvectors and the mode shapes derived from them).
pub const DENSE_BYTES_PER_ENTRY: f64 = 64.0;

const GIB: f64 = (1u64 << 30) as f64;

/// `x <= max`, false for NaN.
fn within(x: f64, max: f64) -> bool {
    x.partial_cmp(&max).is_some_and(|o| o.is_le())
}

impl Budget {
    /// Checks a time run: `duration_s` sampled every `dt_s`, `n_states` values per sample,
    /// fastest motion `fastest_rad_s` (see [`crate::model::system::System::fastest_rate_rad_s`]),
    /// and sampled controllers at `control_rates_hz`.
    pub fn check_run(
        &self,
        duration_s: f64,
        dt_s: f64,
        n_states: usize,
        fastest_rad_s: f64,
        control_rates_hz: &[f64],
    ) -> Result<(), BudgetError> {
        let samples = (duration_s / dt_s).floor() + 1.0;
        // a sample interval below the resolution of the time itself cannot be sampled
        let unresolved = duration_s + dt_s == duration_s;
        if !within(samples, self.max_samples as f64) || unresolved {
            return Err(BudgetError::Samples {
                samples: if unresolved { f64::INFINITY } else { samples },
                duration_s,
                dt_s,
                max: self.max_samples,
            });
        }
        let bytes = samples * n_states as f64 * BYTES_PER_SAMPLE_VALUE;
        if !within(bytes, self.max_memory_bytes as f64) {
            return Err(BudgetError::Memory {
                limit: Limit::RunMemory,
                what: format!("a time history of {samples:.3e} samples of {n_states} values"),
                gib: bytes / GIB,
                max_gib: self.max_memory_bytes as f64 / GIB,
                note: String::new(),
            });
        }
        let motion = duration_s * fastest_rad_s / std::f64::consts::TAU * STEPS_PER_PERIOD;
        let control: f64 = control_rates_hz.iter().map(|r| duration_s * r).sum();
        let (steps, why) = if motion >= control {
            (
                motion,
                format!(
                    "the fastest motion, {fastest_rad_s:.3e} rad/s, over {duration_s} s, at \
                     {STEPS_PER_PERIOD} steps per period at least; the stiffest element or the \
                     spin sets it"
                ),
            )
        } else {
            (
                control,
                format!("the controllers' samples over {duration_s} s"),
            )
        };
        if !within(steps, self.max_steps as f64) {
            return Err(BudgetError::Steps {
                steps,
                why,
                max: self.max_steps,
            });
        }
        Ok(())
    }

    /// Checks a dense eigen-analysis of an `n_states × n_states` state matrix.
    pub fn check_dense(&self, n_states: usize, what: &str) -> Result<(), BudgetError> {
        let bytes = DENSE_BYTES_PER_ENTRY * (n_states as f64).powi(2);
        if bytes <= self.max_memory_bytes as f64 {
            Ok(())
        } else {
            Err(BudgetError::Memory {
                limit: Limit::AnalysisMemory,
                what: format!("the dense eigen-analysis of {what} ({n_states} states)"),
                gib: bytes / GIB,
                max_gib: self.max_memory_bytes as f64 / GIB,
                note: format!(
                    " (its time grows as the cube of the states: about {:.0} s per speed at \
                     1e10 flop/s)",
                    25.0 * (n_states as f64).powi(3) / 1e10
                ),
            })
        }
    }

    /// The memory limit from a number of GiB.
    pub fn with_max_memory_gib(mut self, gib: f64) -> Self {
        self.max_memory_bytes = (gib * GIB).min(u64::MAX as f64) as u64;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_steps_and_memory_are_refused_past_their_limits() {
        let b = Budget::default();
        assert!(b.check_run(0.1, 1e-5, 24, 1500.0, &[]).is_ok());
        // 1e-17 s cannot even be added to 0.1 s
        let e = b.check_run(0.1, 1e-17, 24, 1500.0, &[]).unwrap_err();
        assert!(matches!(e, BudgetError::Samples { .. }), "{e}");
        assert_eq!(e.limit(), Limit::Samples);
        assert!(
            e.to_string()
                .contains("more than the sample limit of 10000000"),
            "{e}"
        );
        let e = b.check_run(0.1, 1e-14, 24, 1500.0, &[]).unwrap_err();
        assert!(matches!(e, BudgetError::Samples { .. }), "{e}");
        // a stiffness of 9.2e18 N/m on 20 kg: 6.8e8 rad/s
        let e = b
            .check_run(0.1, 1e-4, 24, (9.2e18f64 / 20.0).sqrt(), &[])
            .unwrap_err();
        assert_eq!(e.limit(), Limit::Steps);
        assert!(e.to_string().contains("the step limit of 2000000"), "{e}");
        let e = b.check_run(0.1, 1e-4, 24, 1500.0, &[1e9]).unwrap_err();
        assert!(e.to_string().contains("controllers"), "{e}");
        assert!(b.check_dense(1200, "a chain").is_ok());
        let e = b.check_dense(120_000, "a chain").unwrap_err();
        assert_eq!(e.limit(), Limit::AnalysisMemory);
        assert!(
            e.to_string().contains("the memory limit of 4.000 GiB"),
            "{e}"
        );
        // a time history too large for the memory limit, within the sample limit
        let e = b
            .with_max_memory_gib(1e-3)
            .check_run(1.0, 1e-5, 24, 1500.0, &[])
            .unwrap_err();
        assert_eq!(e.limit(), Limit::RunMemory, "{e}");
        // the library's messages name the limit, not the options of the command line
        for e in [
            b.check_run(0.1, 1e-14, 24, 1500.0, &[]).unwrap_err(),
            b.check_run(0.1, 1e-4, 24, 1500.0, &[1e9]).unwrap_err(),
            b.check_dense(120_000, "a chain").unwrap_err(),
        ] {
            assert!(!e.to_string().contains("--"), "{e}");
        }
        assert!(b.with_max_memory_gib(1e4).check_dense(120_000, "x").is_ok());
    }
}
