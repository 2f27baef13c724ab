//! The model: its state, the one-sample update (forgetting, the rank-one
//! posterior update, the guards) and what it tells (weights, noise,
//! predictive), and its conversion to another scalar type.

use nalgebra::{SMatrix, SVector};

use super::error::BlrError;
use super::forgetting::{inflate, Anchor, Forgetting};
use super::guards::{GuardActivity, Guards};
use super::positive_definite::{repair_positive_definite, symmetrised};
use super::predictive::Predictive;
use super::prior::NigPrior;
use crate::Scalar;

/// Recursive Bayesian linear regression with a Normal-Inverse-Gamma posterior
/// over `D` weights and the noise variance (see the module docs).
///
/// Invariant: `a > 1` from construction on and after every update, so the
/// predictive distribution always has a finite variance, which the SMPC's
/// chance constraints propagate. Construction refuses `a ≤ 1`
/// ([`NigPrior::validate`]) and a noise forgetting `λ_σ ≤ ½`, the factors
/// under which the update could drive `a` to 1 or below
/// ([`Forgetting::validate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RecursiveBlr<T: Scalar, const D: usize> {
    pub(super) mean: SVector<T, D>,
    pub(super) covariance: SMatrix<T, D, D>,
    pub(super) a: T,
    pub(super) b: T,
    pub(super) forgetting: Forgetting<T>,
    pub(super) inv_lambda_w: T,
    pub(super) guards: Guards<T, D>,
    pub(super) activity: GuardActivity,
    pub(super) anchor: Anchor<T, D>,
}

impl<T: Scalar, const D: usize> RecursiveBlr<T, D> {
    /// All zero: no model at all (the blank state of an unconfigured
    /// controller, replaced before any use).
    pub(crate) const fn zeroed() -> Self {
        RecursiveBlr {
            mean: crate::scalar::zeros(),
            covariance: crate::scalar::zeros(),
            a: T::ZERO,
            b: T::ZERO,
            forgetting: Forgetting::zeroed(),
            inv_lambda_w: T::ZERO,
            guards: Guards {
                max_variance: crate::scalar::zeros(),
                min_b: T::ZERO,
            },
            activity: GuardActivity {
                inflation_capped: 0,
                covariance_repaired: 0,
                noise_floored: 0,
            },
            anchor: Anchor::NONE,
        }
    }
}

impl<T: Scalar, const D: usize> RecursiveBlr<T, D> {
    /// Starts from a prior (or any NIG posterior) with [`Guards::for_prior`].
    ///
    /// `P0` is stored symmetrised (its upper triangle mirrored).
    pub fn new(prior: NigPrior<T, D>, forgetting: Forgetting<T>) -> Result<Self, BlrError> {
        prior.validate()?;
        forgetting.validate()?;
        let guards = Guards::for_prior(&prior);
        Ok(Self {
            mean: prior.mean,
            covariance: symmetrised(&prior.covariance),
            a: prior.a,
            b: prior.b,
            forgetting,
            inv_lambda_w: T::ONE / forgetting.weights,
            guards,
            activity: GuardActivity::default(),
            anchor: Anchor::NONE,
        })
    }

    /// Replaces the guards (validated); the state is untouched.
    pub fn with_guards(mut self, guards: Guards<T, D>) -> Result<Self, BlrError> {
        guards.validate()?;
        self.guards = guards;
        Ok(self)
    }

    /// Absorbs one sample `(φ, y)`: forgetting, then the rank-one posterior
    /// update (module docs), then the guards. `a` stays above 1
    /// ([`Forgetting::validate`]).
    ///
    /// A non-finite `φ` or `y` is rejected with [`BlrError::NonFiniteSample`];
    /// an update that would overflow or could not keep `P` positive definite is
    /// rejected too. On any error the state is unchanged, bit for bit.
    pub fn update(&mut self, phi: &SVector<T, D>, y: T) -> Result<(), BlrError> {
        if !(y.finite() && phi.iter().all(|x| x.finite())) {
            return Err(BlrError::NonFiniteSample);
        }
        let mut covariance = self.covariance;
        let mut prior_mean = self.mean;
        // Anchored forgetting, or the plain inflation where there is no
        // anchor or its inversions fail (a `P` too ill-conditioned to
        // invert in this precision): the model keeps learning either way.
        let anchored = self.anchor.active
            && self
                .anchor
                .forget(self.forgetting.weights, &mut covariance, &mut prior_mean)
                .is_ok();
        let capped = !anchored
            && inflate(
                self.inv_lambda_w,
                &self.guards.max_variance,
                &mut covariance,
            );
        let a = self.forgetting.noise * self.a + T::of(0.5);
        let b_forgotten = self.forgetting.noise * self.b;

        let gain_unscaled = covariance * phi; // Pφ
        let innovation_variance = T::ONE + phi.dot(&gain_unscaled); // s
        let innovation = y - phi.dot(&prior_mean); // e
        let gain = gain_unscaled / innovation_variance; // k
        let mean = prior_mean + gain * innovation;
        // P − s k kᵀ = P − (Pφ) kᵀ, upper triangle mirrored so P stays exactly symmetric.
        for j in 0..D {
            for i in 0..=j {
                let value = covariance[(i, j)] - gain_unscaled[i] * gain[j];
                covariance[(i, j)] = value;
                covariance[(j, i)] = value;
            }
        }
        let mut b =
            b_forgotten + innovation * innovation / (innovation_variance + innovation_variance);
        let floored = b < self.guards.min_b;
        if floored {
            b = self.guards.min_b;
        }
        let all_finite = innovation_variance.finite()
            && a.finite()
            && b.finite()
            && mean.iter().all(|x| x.finite())
            && covariance.iter().all(|x| x.finite());
        if !all_finite {
            return Err(BlrError::Overflow);
        }
        let repaired = repair_positive_definite(&mut covariance)?;

        self.mean = mean;
        self.covariance = covariance;
        self.a = a;
        self.b = b;
        let bump = |count: &mut u64, happened: bool| {
            if happened {
                *count = count.saturating_add(1);
            }
        };
        bump(&mut self.activity.inflation_capped, capped);
        bump(&mut self.activity.covariance_repaired, repaired);
        bump(&mut self.activity.noise_floored, floored);
        Ok(())
    }

    /// Anchors stabilised forgetting at the current posterior with strength
    /// `ρ ∈ (0, 1]`: from the next update on, forgetting pulls the weights
    /// back towards today's mean with `ρ` times today's information, instead
    /// of only inflating `P`, so that weights a stretch without excitation
    /// cannot move drift back to where the data put them. `ρ = 0` removes
    /// the anchor.
    ///
    /// # Errors
    /// [`BlrError::InvalidForgetting`] unless `ρ ∈ [0, 1]`;
    /// [`BlrError::Overflow`] if `P` cannot be inverted.
    pub fn anchor_at_posterior(&mut self, strength: T) -> Result<(), BlrError> {
        if !(strength.finite() && strength >= T::ZERO && strength <= T::ONE) {
            return Err(BlrError::InvalidForgetting);
        }
        if strength == T::ZERO {
            self.anchor = Anchor::NONE;
            return Ok(());
        }
        self.anchor = Anchor::at(&self.covariance, &self.mean, strength)?;
        Ok(())
    }

    /// Whether forgetting is anchored ([`RecursiveBlr::anchor_at_posterior`]).
    pub fn is_anchored(&self) -> bool {
        self.anchor.active
    }

    /// The posterior predictive distribution of `y` at features `phi`
    /// (non-finite `phi` gives non-finite fields).
    pub fn predict(&self, phi: &SVector<T, D>) -> Predictive<T> {
        Predictive::of_posterior(&self.mean, &self.covariance, self.a, self.b, phi)
    }

    /// Log posterior-predictive density of `y` at `phi` (Student-t; see
    /// [`Predictive::log_density`]): the per-sample log-likelihood for online
    /// model selection.
    pub fn log_predictive(&self, phi: &SVector<T, D>, y: T) -> T {
        self.predict(phi).log_density(y)
    }

    /// Posterior mean `m` of the weights.
    pub fn weights(&self) -> &SVector<T, D> {
        &self.mean
    }

    /// Posterior mean of `σ²`, `b/(a − 1)`, which exists because `a > 1`
    /// always holds (see [`NigPrior::validate`]); saturates at `T::MAX` where
    /// it overflows.
    pub fn noise_variance(&self) -> T {
        (self.b / (self.a - T::ONE)).min(T::MAX)
    }

    /// Covariance factor `P` (the weights' covariance in units of `σ²`).
    pub fn covariance_factor(&self) -> &SMatrix<T, D, D> {
        &self.covariance
    }

    /// Marginal posterior covariance of the weights, `E[σ²]·P = b/(a − 1)·P`
    /// (entries saturate at `±T::MAX` where they overflow).
    pub fn weight_covariance(&self) -> SMatrix<T, D, D> {
        let sigma2 = self.noise_variance();
        self.covariance
            .map(|p| (p * sigma2).max(-T::MAX).min(T::MAX))
    }

    /// Inverse-gamma shape `a`.
    pub fn a(&self) -> T {
        self.a
    }

    /// Inverse-gamma scale `b`.
    pub fn b(&self) -> T {
        self.b
    }

    /// The current state as a Normal-Inverse-Gamma distribution (for example
    /// to store it, or to use it as the prior of another model).
    pub fn posterior(&self) -> NigPrior<T, D> {
        NigPrior {
            mean: self.mean,
            covariance: self.covariance,
            a: self.a,
            b: self.b,
        }
    }

    /// The forgetting factors in use.
    pub fn forgetting(&self) -> Forgetting<T> {
        self.forgetting
    }

    /// Changes the forgetting factors from the next update on (validated;
    /// unchanged on error).
    pub fn set_forgetting(&mut self, forgetting: Forgetting<T>) -> Result<(), BlrError> {
        forgetting.validate()?;
        self.forgetting = forgetting;
        self.inv_lambda_w = T::ONE / forgetting.weights;
        Ok(())
    }

    /// The guards in use.
    pub fn guards(&self) -> &Guards<T, D> {
        &self.guards
    }

    /// How often each guard has acted.
    pub fn guard_activity(&self) -> GuardActivity {
        self.activity
    }

    /// The same model in another scalar type (typically fitted in `f64` on
    /// the host, run in `f32` on the device). The result is re-validated in
    /// `U`: [`BlrError::Overflow`] if a value does not fit, an invalid-prior
    /// error if `P` is no longer positive definite after rounding (or `a`
    /// rounds to 1, [`BlrError::PriorShapeAtMostOne`]; likewise
    /// [`BlrError::InvalidForgetting`] for a `λ_σ` that rounds to ½). A `min_b`
    /// that underflows in `U` becomes `U::EPSILON·b`.
    pub fn cast<U: Scalar>(&self) -> Result<RecursiveBlr<U, D>, BlrError> {
        let to = |x: T| U::of(x.to_f64());
        let posterior = NigPrior {
            mean: self.mean.map(to),
            covariance: self.covariance.map(to),
            a: to(self.a),
            b: to(self.b),
        };
        if posterior.validate() == Err(BlrError::PriorNotFinite) {
            return Err(BlrError::Overflow);
        }
        let forgetting = Forgetting {
            weights: to(self.forgetting.weights),
            noise: to(self.forgetting.noise),
        };
        let mut min_b = to(self.guards.min_b);
        if !(min_b.finite() && min_b > U::ZERO) {
            min_b = U::EPSILON * posterior.b;
        }
        let guards = Guards {
            max_variance: self.guards.max_variance.map(to),
            min_b,
        };
        let mut converted = RecursiveBlr::new(posterior, forgetting)?.with_guards(guards)?;
        converted.activity = self.activity;
        converted.anchor = Anchor {
            active: self.anchor.active,
            information: self.anchor.information.map(to),
            information_mean: self.anchor.information_mean.map(to),
        };
        Ok(converted)
    }
}
