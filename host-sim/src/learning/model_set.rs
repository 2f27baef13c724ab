//! The model set a controller is built from: the learned input-feature
//! pairs, and both pair kinds' initial online models fitted to the training
//! log (Sec. V) and tempered to the online forgetting's memory.

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::CandidateModel;
use infeat::input_feature::{FeatureModel, IdentityFeature, LearnedFeature};
use infeat::{Channel, Interval, Scalar};
use nalgebra::{Matrix2, Vector2};

use crate::learning::training::{identity_blr_samples, TrainedModels};
use crate::world::dataset::{channel_limits, ChannelData, Log};

/// The forgetting of the online models the simulator builds (demo, `train`,
/// benchmarks): `λ_w = λ_σ = 0.995`, memories of about 200 samples (20 s at
/// 10 Hz): a memory of 100 samples chases the noise of the finite-difference
/// targets, one of 1000 follows a terrain change too slowly (the measurements:
/// docs/DECISIONS.md).
pub fn online_forgetting() -> Forgetting<f64> {
    Forgetting {
        weights: 0.995,
        noise: 0.995,
    }
}

/// How certain the initial online models are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitialConfidence {
    /// The batch posterior of all training samples as it is.
    Batch,
    /// The batch posterior [`temper`]ed to the forgetting's memory (the
    /// default).
    ForgettingMemory,
}

/// The learned pairs and both pair kinds' initial online models.
#[derive(Debug, Clone)]
pub struct ModelSet {
    /// Learned forward and inverse networks, speed then turn rate.
    pub learned: [LearnedFeature<f64>; 2],
    /// Online models of the identity pair fitted to the training data.
    pub identity_online: [RecursiveBlr<f64, 2>; 2],
    /// Online models of the learned pair fitted to the training data.
    pub learned_online: [RecursiveBlr<f64, 2>; 2],
    /// Command limits the data were collected in and the controller obeys,
    /// speed then turn rate.
    pub limits: [Interval<f64>; 2],
}

impl ModelSet {
    /// The trained pairs with both pair kinds' online models fitted to the
    /// training `log` ([`ModelSet::from_features`]).
    pub fn new(
        trained: TrainedModels,
        log: &Log,
        limits: [Interval<f64>; 2],
        forgetting: Forgetting<f64>,
    ) -> anyhow::Result<Self> {
        Self::from_features(
            [
                trained.speed.learned_feature(),
                trained.turn_rate.learned_feature(),
            ],
            log,
            limits,
            forgetting,
        )
    }

    /// Both pair kinds' online models for the learned pairs `learned`
    /// (speed, turn rate), fitted to `log` by batch Bayesian linear
    /// regression from a weak prior (Sec. V: "initial values for the linear
    /// model parameters are calculated using the dataset used to train the
    /// input-feature model pairs"), then [`temper`]ed to the memory of
    /// `forgetting`.
    pub fn from_features(
        learned: [LearnedFeature<f64>; 2],
        log: &Log,
        limits: [Interval<f64>; 2],
        forgetting: Forgetting<f64>,
    ) -> anyhow::Result<Self> {
        Self::with_confidence(
            learned,
            log,
            limits,
            forgetting,
            InitialConfidence::ForgettingMemory,
        )
    }

    /// As [`ModelSet::from_features`], with the initial online models'
    /// confidence chosen by `confidence`.
    pub fn with_confidence(
        learned: [LearnedFeature<f64>; 2],
        log: &Log,
        limits: [Interval<f64>; 2],
        forgetting: Forgetting<f64>,
        confidence: InitialConfidence,
    ) -> anyhow::Result<Self> {
        // Weak prior: w ≈ (1, 0) (feature = acceleration), wide, with a
        // noise scale of order (0.3 m/s²)²; the data dominate it at once.
        let prior = NigPrior {
            mean: Vector2::new(1.0, 0.0),
            covariance: Matrix2::identity() * 10.0,
            a: 2.0,
            b: 0.1,
        };
        let fit = |samples: Vec<([f64; 2], f64)>| {
            let n = samples.len();
            let batch = RecursiveBlr::from_batch(
                prior,
                forgetting,
                samples
                    .into_iter()
                    .map(|([a, b], y)| (Vector2::new(a, b), y)),
            )
            .map_err(|e| anyhow::anyhow!("initial online model: {e}"))?;
            match confidence {
                InitialConfidence::Batch => Ok(batch),
                InitialConfidence::ForgettingMemory => temper(&batch, n, forgetting),
            }
        };
        let transitions = log.transitions();
        let mut identity = Vec::new();
        let mut fitted = Vec::new();
        for (ch, pair) in Channel::ALL.into_iter().zip(&learned) {
            let data = ChannelData::from_transitions(&transitions, ch);
            identity.push(fit(identity_blr_samples(&data))?);
            let samples = data
                .samples
                .iter()
                .map(|s| ([pair.forward().forward(&s.inputs()), s.own(ch)], s.rate))
                .collect();
            fitted.push(fit(samples)?);
        }
        let pair = |v: Vec<RecursiveBlr<f64, 2>>| -> anyhow::Result<[RecursiveBlr<f64, 2>; 2]> {
            v.try_into()
                .map_err(|_| anyhow::anyhow!("two channels expected"))
        };
        Ok(Self {
            learned,
            identity_online: pair(identity)?,
            learned_online: pair(fitted)?,
            limits,
        })
    }

    /// The identity candidate (the paper's BLR).
    pub fn identity_candidate(&self) -> CandidateModel<f64> {
        let id = FeatureModel::Identity(IdentityFeature);
        CandidateModel {
            features: [id.clone(), id],
            online: self.identity_online.clone(),
            adapt: true,
        }
    }

    /// The learned candidate, adapting (BLR-DNN) or frozen (DNN).
    pub fn learned_candidate(&self, adapt: bool) -> CandidateModel<f64> {
        let [speed, turn] = self.learned.clone();
        CandidateModel {
            features: [FeatureModel::Learned(speed), FeatureModel::Learned(turn)],
            online: self.learned_online.clone(),
            adapt,
        }
    }

    /// The command limits in `T`; fails unless both are finite and
    /// ordered.
    pub fn command_limits<T: Scalar>(&self) -> anyhow::Result<[Interval<T>; 2]> {
        let i = |ch| {
            channel_limits(&self.limits, ch)
                .map(|iv| Interval {
                    lo: T::of(iv.lo),
                    hi: T::of(iv.hi),
                })
                .ok_or_else(|| anyhow::anyhow!("invalid command limits"))
        };
        Ok([i(Channel::Speed)?, i(Channel::TurnRate)?])
    }
}

/// The batch posterior `batch` of `n` training samples, with its
/// confidence cut to the memory of the online model's `forgetting`.
///
/// The batch fit of 25 000 samples is as certain as 25 000 samples make it:
/// its covariance factor is about `1/n` of what the recursive update holds
/// in steady state, `(1 − λ_w)·(Σφφᵀ/n)⁻¹`. Forgetting inflates it by only
/// `1/λ_w` per sample, so the online model would need `ln(n (1 − λ_w))/(1 −
/// λ_w)` ≈ 550 samples (55 s at 10 Hz, most of a lap of the test course)
/// before new data moved it. So the mean is the batch mean, but the covariance factor is
/// scaled by `n (1 − λ_w)` and the noise shape `a` capped at its steady
/// state `1/(2(1 − λ_σ))` (with `b` scaled alike, so the noise estimate
/// `b/a` is kept): the state a recursive model with this forgetting reaches
/// on the training data stream, but with the information of every sample.
/// Without forgetting (`λ = 1`) the batch posterior is returned as it is.
pub fn temper(
    batch: &RecursiveBlr<f64, 2>,
    n: usize,
    forgetting: Forgetting<f64>,
) -> anyhow::Result<RecursiveBlr<f64, 2>> {
    let post = batch.posterior();
    let memory_w = 1.0 / (1.0 - forgetting.weights);
    let settled_a = 0.5 / (1.0 - forgetting.noise);
    let scale = (n as f64 / memory_w).max(1.0);
    let a = post.a.min(settled_a);
    let tempered = NigPrior {
        mean: post.mean,
        covariance: post.covariance * scale,
        a,
        b: post.b * a / post.a,
    };
    RecursiveBlr::new(tempered, forgetting)
        .and_then(|b| b.with_guards(*batch.guards()))
        .map_err(|e| anyhow::anyhow!("tempering the initial online model: {e}"))
}
