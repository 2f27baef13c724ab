//! Online model selection among candidate model pairs: paper Sec. III-B,
//! eq. (17), as used in Sec. V-A3 and Fig. 7.
//!
//! Each candidate `j` (an input-feature model pair with its own online model)
//! scores every new sample by its log-likelihood `ln p(ξ'ᵢ | uᵢ, sᵢ, ξᵢ, c = j)`,
//! for instance [`crate::blr::RecursiveBlr::log_predictive`]. Every `period`
//! samples the posterior over candidates is
//!
//! ```text
//! p(c = j | D⁻) ∝ med_i p(ξ'ᵢ | …, c = j) · p(c = j)          (17)
//! ```
//!
//! over a sliding window of the last `W` samples, and the controller switches
//! to the most likely candidate only when it is at least `(1 + threshold)`
//! times as likely as the active one: the dead band of Fig. 7 that stops two
//! similar models from chattering. The paper evaluates every 2 s (20 samples
//! at 10 Hz) with a 10 % threshold and a uniform prior, which are the
//! defaults here.
//!
//! The scores can instead be the window's summed log-likelihoods, or all
//! samples' discounted per sample ([`Aggregate::Sum`],
//! [`SelectorConfig::evidence_discount`]), each sample's say capped
//! ([`SelectorConfig::influence_cap`]); the controller can score each
//! candidate with its online models as loaded rather than adapting
//! ([`Evidence`]). The reference robot's preset does
//! (`preset::selection`). Whatever the scores, a switch never goes to a
//! candidate whose evidence is below the active one's.
//!
//! Everything is in log space: the median of log-likelihoods is the log of the
//! median likelihood (the logarithm is monotone), the prior adds, and the
//! normaliser is a log-sum-exp, so a likelihood far below the smallest
//! representable probability still ranks correctly. For an even window the
//! median is the mean of the two middle *log*-likelihoods, i.e. the geometric
//! mean of the two middle likelihoods.
//!
//! The selector is independent of how the likelihoods are produced, keeps no
//! allocation (`M·W` scalars inline) and never panics.
//!
//! Samples and evaluations:
//! * every candidate is scored on every sample, active or not — the inactive
//!   ones keep adapting elsewhere and must be ready to take over;
//! * a NaN or infinite log-likelihood (a candidate that failed on a sample, or
//!   a degenerate density) is recorded as the floor
//!   `−`[`SelectorConfig::log_likelihood_bound`], a sample the candidate all
//!   but cannot explain; finite values are clamped into `±bound`. One bad
//!   sample thus moves a median by at most one rank and can never make the
//!   posterior NaN;
//! * before the window has filled, each evaluation uses the samples available
//!   (at least one, since evaluations happen only after `period ≥ 1` samples).
//!
//! # Example
//!
//! ```
//! use infeat::model_selection::{ModelSelector, SelectorConfig};
//!
//! // Two candidates, window of 20, the paper's defaults; model 1 explains the data better.
//! let mut selector = ModelSelector::<f64, 2, 20>::new(SelectorConfig::default())?;
//! let mut switched = None;
//! for _ in 0..20 {
//!     if let Some(s) = selector.observe(&[-3.0, -1.0]) {
//!         switched = Some(s);
//!     }
//! }
//! // Evaluated after 20 samples: model 1 explains the data far better.
//! assert!(switched.is_some_and(|s| s.from == 0 && s.to == 1 && s.probability > 0.85));
//! assert_eq!(selector.active(), 1);
//! # Ok::<(), infeat::model_selection::SelectorError>(())
//! ```

use core::fmt;

use crate::scalar::{self, Scalar};

/// Why a selector could not be built. Nothing is constructed on error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SelectorError {
    /// `M = 0`: there is nothing to select from.
    NoCandidates,
    /// `W = 0`: the sliding window must hold at least one sample.
    EmptyWindow,
    /// `period = 0`.
    ZeroPeriod,
    /// The threshold was negative or not finite.
    InvalidThreshold,
    /// A log-prior entry was not finite.
    InvalidLogPrior,
    /// The initial candidate index was not below `M`.
    InvalidInitial,
    /// The log-likelihood bound was not finite and strictly positive.
    InvalidBound,
    /// The influence cap was negative or not finite.
    InvalidInfluenceCap,
    /// The evidence discount was not in `[0, 1)`.
    InvalidDiscount,
}

impl fmt::Display for SelectorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self {
            Self::NoCandidates => "no candidate models",
            Self::EmptyWindow => "window length is zero",
            Self::ZeroPeriod => "evaluation period is zero",
            Self::InvalidThreshold => "switching threshold negative or not finite",
            Self::InvalidLogPrior => "log prior not finite",
            Self::InvalidInitial => "initial model index out of range",
            Self::InvalidBound => "log-likelihood bound not finite and positive",
            Self::InvalidInfluenceCap => "influence cap negative or not finite",
            Self::InvalidDiscount => "evidence discount not in [0, 1)",
        };
        f.write_str(what)
    }
}

impl core::error::Error for SelectorError {}

/// How a candidate's per-sample log-likelihoods over the window become its
/// score.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum Aggregate {
    /// The median, eq. (17): one sample's worth of evidence, robust to an
    /// outlier but too weak to tell similar candidates apart when the
    /// measurement noise dominates each sample's density.
    #[default]
    Median,
    /// The sum (the product of the likelihoods, the posterior of
    /// independent samples): the window's whole evidence. Its best-scored
    /// candidate is the one with the lowest mean negative log predictive
    /// density over the window. The clamp of each value to the bound
    /// keeps one failed sample from deciding alone only as far as the
    /// bound does.
    Sum,
}

/// Which predictive density a candidate's per-sample log-likelihood comes
/// from (the controller reads it; the selector weighs what it is given).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum Evidence {
    /// The candidate's adapting online model, as the paper scores it:
    /// candidates that all adapt to the same data come to predict alike.
    #[default]
    Adapting,
    /// The candidate's online model as it was loaded (its offline fit),
    /// kept beside the adapting one as a reference: what the pair predicts
    /// of the ground it was trained for, which adaptation does not blur.
    Reference,
    /// The sum of both log-likelihoods.
    Both,
}

/// Settings of a [`ModelSelector`] over `M` candidates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectorConfig<T, const M: usize> {
    /// Evaluate the posterior every `period` samples (default 20 = 2 s at 10 Hz).
    pub period: u16,
    /// Switch only if `p_best ≥ (1 + threshold)·p_active` (default 0.1, the
    /// paper's 10 %). `0` switches whenever another model is strictly more likely.
    pub threshold: T,
    /// `ln p(c = j)`, up to a common constant (default uniform, `−ln M`).
    pub log_prior: [T; M],
    /// The candidate active before the first switch (default 0).
    pub initial: usize,
    /// Log-likelihoods are clamped into `[−bound, bound]`, and non-finite ones
    /// recorded as `−bound` (default `10⁶`: below any genuine log-likelihood,
    /// yet far from overflow in `f32`).
    pub log_likelihood_bound: T,
    /// How the window's log-likelihoods make a score (default the paper's
    /// median).
    pub aggregate: Aggregate,
    /// Which density the controller scores the candidates with (default
    /// the paper's adapting models).
    pub evidence: Evidence,
    /// The most one sample can tell against a candidate, in nats: each
    /// sample's log-likelihood is raised to at least the sample's best
    /// candidate's minus this (`0`: no cap, the default). Under
    /// [`Aggregate::Sum`] a localisation outlier, or a short noisy burst,
    /// then moves the scores by at most this per sample, so that it cannot
    /// cross a dead band of more than a few caps alone.
    pub influence_cap: T,
    /// Under [`Aggregate::Sum`], the factor `λ ∈ [0, 1)` by which the
    /// evidence of older samples is discounted per sample, the evidence
    /// then running over every sample since the last reset or cleared
    /// window (`0`, the default: the sum over the window alone). A memory
    /// of `1/(1 − λ)` samples lets a small but lasting advantage add up
    /// beyond the window, while a change still overturns it at the rate of
    /// its own evidence.
    pub evidence_discount: T,
}

impl<T: Scalar, const M: usize> SelectorConfig<T, M> {
    /// All zero (invalid: period 0; the blank state of an unconfigured
    /// controller).
    pub(crate) const fn zeroed() -> Self {
        SelectorConfig {
            period: 0,
            threshold: T::ZERO,
            log_prior: [T::ZERO; M],
            initial: 0,
            log_likelihood_bound: T::ZERO,
            aggregate: Aggregate::Median,
            evidence: Evidence::Adapting,
            influence_cap: T::ZERO,
            evidence_discount: T::ZERO,
        }
    }
}

impl<T: Scalar, const M: usize> Default for SelectorConfig<T, M> {
    fn default() -> Self {
        let uniform = -scalar::ln(T::of(M.max(1) as f64));
        Self {
            period: 20,
            threshold: T::of(0.1),
            log_prior: [uniform; M],
            initial: 0,
            log_likelihood_bound: T::of(1.0e6),
            aggregate: Aggregate::Median,
            evidence: Evidence::Adapting,
            influence_cap: T::ZERO,
            evidence_discount: T::ZERO,
        }
    }
}

impl<T: Scalar, const M: usize> SelectorConfig<T, M> {
    /// Checks every field (and `M ≥ 1`).
    pub fn validate(&self) -> Result<(), SelectorError> {
        if M == 0 {
            return Err(SelectorError::NoCandidates);
        }
        if self.period == 0 {
            return Err(SelectorError::ZeroPeriod);
        }
        if !(self.threshold.finite() && self.threshold >= T::ZERO) {
            return Err(SelectorError::InvalidThreshold);
        }
        if !self.log_prior.iter().all(|p| p.finite()) {
            return Err(SelectorError::InvalidLogPrior);
        }
        if self.initial >= M {
            return Err(SelectorError::InvalidInitial);
        }
        if !(self.log_likelihood_bound.finite() && self.log_likelihood_bound > T::ZERO) {
            return Err(SelectorError::InvalidBound);
        }
        if !(self.influence_cap.finite() && self.influence_cap >= T::ZERO) {
            return Err(SelectorError::InvalidInfluenceCap);
        }
        if !(self.evidence_discount >= T::ZERO && self.evidence_discount < T::ONE) {
            return Err(SelectorError::InvalidDiscount);
        }
        Ok(())
    }
}

/// A change of the active candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switch<T> {
    /// The candidate active before.
    pub from: usize,
    /// The candidate active now.
    pub to: usize,
    /// Posterior probability of `to` at the evaluation that switched.
    pub probability: T,
}

/// Selects among `M` candidate models from the median likelihood over a
/// sliding window of the last `W` samples (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSelector<T: Scalar, const M: usize, const W: usize> {
    config: SelectorConfig<T, M>,
    /// `window[j]` is candidate `j`'s ring of recent log-likelihoods.
    window: [[T; W]; M],
    /// Next slot to write, `< W`.
    head: usize,
    /// Valid samples in each ring, `≤ W`.
    filled: usize,
    since_evaluation: u16,
    samples_seen: u64,
    /// The discounted evidence of every candidate
    /// ([`SelectorConfig::evidence_discount`]).
    discounted: [T; M],
    active: usize,
    log_posterior: [T; M],
    /// `ln(1 + threshold)`, the dead band in log space.
    log_margin: T,
}

impl<T: Scalar, const M: usize, const W: usize> ModelSelector<T, M, W> {
    /// An unconfigured selector (zero configuration; replaced before use).
    pub(crate) const fn zeroed() -> Self {
        Self {
            config: SelectorConfig::zeroed(),
            window: [[T::ZERO; W]; M],
            head: 0,
            filled: 0,
            since_evaluation: 0,
            samples_seen: 0,
            active: 0,
            log_posterior: [T::ZERO; M],
            log_margin: T::ZERO,
            discounted: [T::ZERO; M],
        }
    }

    /// A selector with `config` (validated) and an empty window; the posterior
    /// starts at the normalised prior.
    pub fn new(config: SelectorConfig<T, M>) -> Result<Self, SelectorError> {
        config.validate()?;
        if W == 0 {
            return Err(SelectorError::EmptyWindow);
        }
        Ok(Self {
            config,
            window: [[T::ZERO; W]; M],
            head: 0,
            filled: 0,
            since_evaluation: 0,
            samples_seen: 0,
            active: config.initial,
            log_posterior: normalised(&config.log_prior),
            log_margin: scalar::ln_1p(config.threshold),
            discounted: [T::ZERO; M],
        })
    }

    /// Records one sample's log-likelihood under every candidate and, every
    /// `period` samples, re-evaluates the posterior. Returns the switch if the
    /// evaluation changed the active candidate.
    pub fn observe(&mut self, log_likelihoods: &[T; M]) -> Option<Switch<T>> {
        let bound = self.config.log_likelihood_bound;
        let recorded = log_likelihoods.map(|value| {
            if value.finite() {
                value.max(-bound).min(bound)
            } else {
                -bound
            }
        });
        let cap = self.config.influence_cap;
        let floor = if cap > T::ZERO {
            recorded.iter().copied().fold(-bound, T::max) - cap
        } else {
            -bound
        };
        let discount = self.config.evidence_discount;
        for ((ring, &value), acc) in self
            .window
            .iter_mut()
            .zip(recorded.iter())
            .zip(self.discounted.iter_mut())
        {
            let value = value.max(floor);
            if let Some(slot) = ring.get_mut(self.head) {
                *slot = value;
            }
            *acc = discount * *acc + value;
        }
        self.head = if self.head + 1 >= W { 0 } else { self.head + 1 };
        self.filled = (self.filled + 1).min(W);
        self.samples_seen = self.samples_seen.saturating_add(1);
        self.since_evaluation = self.since_evaluation.saturating_add(1);
        if self.since_evaluation < self.config.period {
            return None;
        }
        self.since_evaluation = 0;
        self.evaluate()
    }

    /// Eq. (17) on the current window, then the dead-band switching rule.
    fn evaluate(&mut self) -> Option<Switch<T>> {
        let mut evidence = [T::ZERO; M];
        for (e, ring) in evidence.iter_mut().zip(self.window.iter()) {
            let values = ring.get(..self.filled).unwrap_or(&[]);
            *e = match self.config.aggregate {
                Aggregate::Median => median::<T, W>(values, -self.config.log_likelihood_bound),
                Aggregate::Sum if self.config.evidence_discount > T::ZERO => T::ZERO,
                Aggregate::Sum => values.iter().fold(T::ZERO, |acc, &v| acc + v),
            };
        }
        if self.config.aggregate == Aggregate::Sum && self.config.evidence_discount > T::ZERO {
            evidence = self.discounted;
        }
        let mut scores = self.config.log_prior;
        for (score, &e) in scores.iter_mut().zip(evidence.iter()) {
            *score += e;
        }
        self.log_posterior = normalised(&scores);

        // Ties go to the active candidate, so equal models never switch.
        let active_log_p = self.log_posterior.get(self.active).copied()?;
        let mut best = self.active;
        let mut best_log_p = active_log_p;
        for (j, &log_p) in self.log_posterior.iter().enumerate() {
            if log_p > best_log_p {
                best = j;
                best_log_p = log_p;
            }
        }
        if best == self.active || best_log_p - active_log_p < self.log_margin {
            return None;
        }
        // Never onto a candidate whose recent samples explain the data worse
        // than the active one's (a prior can rank it first without them).
        match (evidence.get(best), evidence.get(self.active)) {
            (Some(b), Some(a)) if b > a => {}
            _ => return None,
        }
        let switch = Switch {
            from: self.active,
            to: best,
            probability: scalar::exp(best_log_p),
        };
        self.active = best;
        Some(switch)
    }

    /// Index of the active candidate.
    pub fn active(&self) -> usize {
        // Always below `M` (`initial` is checked, a switch picks an index
        // of the posterior); the `min` lets the optimiser see it, so that
        // indexing the candidates with it cannot panic.
        self.active.min(M.saturating_sub(1))
    }

    /// Posterior probabilities from the last evaluation (the prior before the
    /// first); they sum to one.
    pub fn posterior(&self) -> [T; M] {
        self.log_posterior.map(scalar::exp)
    }

    /// Natural logarithms of [`posterior`](Self::posterior), normalised by
    /// log-sum-exp.
    pub fn log_posterior(&self) -> [T; M] {
        self.log_posterior
    }

    /// The last sample's log-likelihood under each candidate as recorded
    /// (clamped into the bound); `None` while the window is empty.
    pub fn latest(&self) -> Option<[T; M]> {
        if self.filled == 0 {
            return None;
        }
        let last = if self.head == 0 { W - 1 } else { self.head - 1 };
        let mut out = [T::ZERO; M];
        for (o, ring) in out.iter_mut().zip(self.window.iter()) {
            *o = ring.get(last).copied().unwrap_or(T::ZERO);
        }
        Some(out)
    }

    /// Samples observed since construction or the last [`reset`](Self::reset).
    pub fn samples_seen(&self) -> u64 {
        self.samples_seen
    }

    /// The configuration in use.
    pub fn config(&self) -> &SelectorConfig<T, M> {
        &self.config
    }

    /// Empties the window of recent likelihoods, keeping the posterior and
    /// the active candidate: the next evaluation weighs only samples from
    /// now on (a start after a stop, whose pause is no evidence).
    pub fn clear_window(&mut self) {
        self.head = 0;
        self.filled = 0;
        self.since_evaluation = 0;
        self.discounted = [T::ZERO; M];
    }

    /// Forgets every sample: empty window, posterior back to the prior, the
    /// initial candidate active again.
    pub fn reset(&mut self) {
        self.head = 0;
        self.filled = 0;
        self.since_evaluation = 0;
        self.samples_seen = 0;
        self.discounted = [T::ZERO; M];
        self.active = self.config.initial;
        self.log_posterior = normalised(&self.config.log_prior);
    }
}

/// `scores − logsumexp(scores)`.
fn normalised<T: Scalar, const M: usize>(scores: &[T; M]) -> [T; M] {
    let max = scores.iter().copied().fold(-T::MAX, |m, s| m.max(s));
    let sum = scores
        .iter()
        .fold(T::ZERO, |acc, &s| acc + scalar::exp(s - max));
    // `sum ≥ 1` (the maximum contributes exp(0)), so the logarithm is finite.
    // Subtracting `max` first keeps the result exact for the leaders however
    // large the scores are (`s − max` is exact when `s` is close to `max`).
    let log_sum = scalar::ln(sum);
    scores.map(|s| (s - max) - log_sum)
}

/// Median of finite values (mean of the two middle ones for an even count);
/// `empty` if there are none. Insertion sort on a stack copy: `W` is a
/// window of tens of samples, and the sort indexes only below the length it
/// has checked, where `select_nth_unstable` brought its own panic paths
/// into the control step (see docs/CAPACITIES.md). The values are finite,
/// so the middle ones are the same whatever the algorithm.
fn median<T: Scalar, const W: usize>(values: &[T], empty: T) -> T {
    let mut buffer = [T::ZERO; W];
    let Some(work) = buffer.get_mut(..values.len()) else {
        return empty;
    };
    work.copy_from_slice(values);
    for i in 1..work.len() {
        let mut j = i;
        while j > 0 && work[j - 1] > work[j] {
            work.swap(j - 1, j);
            j -= 1;
        }
    }
    let n = work.len();
    let Some(&upper_middle) = work.get(n / 2) else {
        return empty;
    };
    if n % 2 == 1 {
        return upper_middle;
    }
    // `n ≥ 2` here: even and not empty.
    match work.get(n / 2 - 1) {
        Some(&lower_middle) => (lower_middle + upper_middle) * T::of(0.5),
        None => upper_middle,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median::<f64, 5>(&[3.0, 1.0, 2.0], -9.0), 2.0);
        assert_eq!(median::<f64, 5>(&[4.0, 1.0, 3.0, 2.0], -9.0), 2.5);
        assert_eq!(median::<f64, 5>(&[], -9.0), -9.0);
        assert_eq!(median::<f64, 2>(&[1.0, 2.0, 3.0], -9.0), -9.0);
    }

    #[test]
    fn normalised_sums_to_one_even_far_below_underflow() {
        let log_p = normalised(&[-5000.0f64, -5001.0, -7000.0]);
        let total: f64 = log_p.iter().map(|&l| scalar::exp(l)).sum();
        assert!((total - 1.0).abs() < 1e-12);
        assert!((log_p[0] - log_p[1] - 1.0).abs() < 1e-9);
    }
}
