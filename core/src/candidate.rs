//! A candidate model: one input-feature model pair per channel, each with
//! its own online model. The controller selects among candidates and a
//! model file carries them, so they live below both.

use crate::blr::RecursiveBlr;
use crate::input_feature::{FeatureModel, LearnedFeature};
use crate::Scalar;

/// One candidate model: an input-feature model pair per channel with its
/// own online model per channel.
#[derive(Debug, Clone)]
pub struct CandidateModel<T: Scalar> {
    /// Speed and turn-rate input-feature model pairs.
    pub features: [FeatureModel<T>; 2],
    /// Speed and turn-rate online models (regressor `[ξ'^f, ξ]`).
    pub online: [RecursiveBlr<T, 2>; 2],
    /// Whether the online models learn (`false`: the paper's DNN variant).
    pub adapt: bool,
}

impl<T: Scalar> CandidateModel<T> {
    /// No model, all zero bits (blank learned pairs, zero online models):
    /// the blank state of an unconfigured controller, which a `static`
    /// keeps in `.bss`, and which a model file is read into without a
    /// pair passing through the stack.
    pub(crate) const fn zeroed() -> Self {
        CandidateModel {
            features: [
                FeatureModel::Learned(LearnedFeature::blank()),
                FeatureModel::Learned(LearnedFeature::blank()),
            ],
            online: [RecursiveBlr::zeroed(), RecursiveBlr::zeroed()],
            adapt: false,
        }
    }
}
