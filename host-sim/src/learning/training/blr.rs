//! The `(φ, ξ')` pairs of the batch Bayesian linear regression that gives
//! the online models their initial values (eq. 10 and 19), for the learned
//! pair and the identity pair (the "BLR" baseline), and that regression.

use infeat::blr::{BlrError, Forgetting, NigPrior, RecursiveBlr};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use super::pairs::TrainedChannel;
use crate::world::dataset::ChannelData;

/// Which input-feature pair a regression refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PairKind {
    /// Feature = command (the "BLR" baseline).
    Identity,
    /// The learned forward network.
    Learned,
}

/// The `(φ, ξ')` pairs with `φ = [u, ξ]` of the identity pair (eq. 19 with
/// `ξ'^f = u`).
pub fn identity_blr_samples(data: &ChannelData) -> Vec<([f64; 2], f64)> {
    data.samples
        .iter()
        .map(|s| ([s.command, s.own(data.channel)], s.rate))
        .collect()
}

impl TrainedChannel {
    /// The `(φ, ξ')` pairs of the batch regression that gives the online
    /// model's initial values: `φ = [f(v, ω, u), ξ]` for
    /// [`PairKind::Learned`], `φ = [u, ξ]` for [`PairKind::Identity`].
    pub fn blr_samples(&self, data: &ChannelData, kind: PairKind) -> Vec<([f64; 2], f64)> {
        match kind {
            PairKind::Identity => identity_blr_samples(data),
            PairKind::Learned => data
                .samples
                .iter()
                .map(|s| {
                    (
                        [self.forward_mlp.forward(&s.inputs()), s.own(data.channel)],
                        s.rate,
                    )
                })
                .collect(),
        }
    }

    /// The online model fitted to `data` by batch Bayesian linear
    /// regression from `prior` (paper Sec. III-A3: the initial values come
    /// from the training data); `forgetting` applies to later updates.
    pub fn initial_blr(
        &self,
        data: &ChannelData,
        kind: PairKind,
        prior: NigPrior<f64, 2>,
        forgetting: Forgetting<f64>,
    ) -> Result<RecursiveBlr<f64, 2>, BlrError> {
        let samples = self.blr_samples(data, kind);
        RecursiveBlr::from_batch(
            prior,
            forgetting,
            samples
                .into_iter()
                .map(|([a, b], y)| (SVector::<f64, 2>::new(a, b), y)),
        )
    }
}
