//! A candidate model: one input-feature model pair per channel, each with
//! its own online model. The controller selects among candidates and a
//! model file carries them, so they live below both.
//!
//! A [`CandidateModel`] holds its networks itself: the value a host builds,
//! passes and keeps. A controller holds its candidates in a
//! [`CandidatePool`] instead, whose learned networks sit in a pool sized
//! for the learned candidates alone, so that an identity candidate costs
//! no network's room; it shows them as [`CandidateRef`] views. A model
//! file writes into either through [`CandidateSlots`].

mod pool;

pub use self::pool::CandidatePool;

use crate::blr::RecursiveBlr;
use crate::input_feature::{
    FeatureModel, IdentityFeature, InputFeatureModel, Inversion, LearnedFeature, Refinement,
};
use crate::{Channel, Interval, Scalar, Twist};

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
    /// the blank state a model file is read into without a pair passing
    /// through the stack.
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

    /// Whether any channel runs a learned pair (what takes a pool entry).
    pub fn is_learned(&self) -> bool {
        self.features.iter().any(FeatureModel::depends_on_state)
    }
}

/// One channel's input-feature pair as a controller holds it: the
/// identity, or a learned pair in its pool. [`FeatureModel`] borrowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FeatureRef<'a, T: Scalar> {
    /// A learned forward/inverse network pair.
    Learned(&'a LearnedFeature<T>),
    /// Feature = command (the "BLR" baseline).
    Identity(IdentityFeature),
}

impl<'a, T: Scalar> FeatureRef<'a, T> {
    /// [`FeatureModel::depends_on_state`].
    pub fn depends_on_state(&self) -> bool {
        matches!(self, FeatureRef::Learned(_))
    }

    /// The pair as an owned [`FeatureModel`] (a copy of its networks).
    pub fn to_model(&self) -> FeatureModel<T> {
        match self {
            FeatureRef::Learned(l) => FeatureModel::Learned((*l).clone()),
            FeatureRef::Identity(id) => FeatureModel::Identity(*id),
        }
    }
}

impl<'a, T: Scalar> From<&'a FeatureModel<T>> for FeatureRef<'a, T> {
    fn from(m: &'a FeatureModel<T>) -> Self {
        match m {
            FeatureModel::Learned(l) => FeatureRef::Learned(l),
            FeatureModel::Identity(id) => FeatureRef::Identity(*id),
        }
    }
}

impl<T: Scalar> PartialEq<FeatureModel<T>> for FeatureRef<'_, T> {
    fn eq(&self, other: &FeatureModel<T>) -> bool {
        *self == FeatureRef::from(other)
    }
}

// The same dispatch as `FeatureModel`'s, so that a pooled pair computes
// the very numbers its owned model does.
impl<T: Scalar> InputFeatureModel<T> for FeatureRef<'_, T> {
    #[inline]
    fn feature(&self, xi: &Twist<T>, u: T) -> T {
        match self {
            FeatureRef::Identity(m) => m.feature(xi, u),
            FeatureRef::Learned(m) => m.feature(xi, u),
        }
    }

    #[inline]
    fn feature_and_slope(&self, xi: &Twist<T>, u: T) -> (T, T) {
        match self {
            FeatureRef::Identity(m) => m.feature_and_slope(xi, u),
            FeatureRef::Learned(m) => m.feature_and_slope(xi, u),
        }
    }

    #[inline]
    fn command(&self, xi: &Twist<T>, feature: T, limits: &Interval<T>) -> Inversion<T> {
        match self {
            FeatureRef::Identity(m) => m.command(xi, feature, limits),
            FeatureRef::Learned(m) => m.command(xi, feature, limits),
        }
    }

    #[inline]
    fn reachable(&self, xi: &Twist<T>, limits: &Interval<T>) -> Interval<T> {
        match self {
            FeatureRef::Identity(m) => m.reachable(xi, limits),
            FeatureRef::Learned(m) => m.reachable(xi, limits),
        }
    }
    fn state_lipschitz(&self) -> Option<[T; 2]> {
        match self {
            FeatureRef::Identity(m) => m.state_lipschitz(),
            FeatureRef::Learned(m) => m.state_lipschitz(),
        }
    }
}

/// A candidate as a controller holds it: its pairs (borrowed from the
/// pool), its online models and whether they learn. [`CandidateModel`]
/// borrowed.
#[derive(Debug, Clone, Copy)]
pub struct CandidateRef<'a, T: Scalar> {
    /// Speed and turn-rate input-feature model pairs.
    pub features: [FeatureRef<'a, T>; 2],
    /// Speed and turn-rate online models (regressor `[ξ'^f, ξ]`).
    pub online: &'a [RecursiveBlr<T, 2>; 2],
    /// Whether the online models learn (`false`: the paper's DNN variant).
    pub adapt: bool,
}

impl<T: Scalar> CandidateRef<'_, T> {
    /// The candidate as an owned [`CandidateModel`] (a copy of its
    /// networks: 15 kB in `f32` for a learned one).
    pub fn to_model(&self) -> CandidateModel<T> {
        CandidateModel {
            features: self.features.map(|f| f.to_model()),
            online: self.online.clone(),
            adapt: self.adapt,
        }
    }
}

impl<'a, T: Scalar> From<&'a CandidateModel<T>> for CandidateRef<'a, T> {
    fn from(c: &'a CandidateModel<T>) -> Self {
        CandidateRef {
            features: [(&c.features[0]).into(), (&c.features[1]).into()],
            online: &c.online,
            adapt: c.adapt,
        }
    }
}

/// `M` candidate slots a model file's candidates are written into, in
/// place ([`crate::model_file::ModelFile::candidates_into`]): an array of
/// [`CandidateModel`]s or a controller's [`CandidatePool`].
pub trait CandidateSlots<T: Scalar> {
    /// The number of slots.
    fn slots(&self) -> usize;

    /// How many of the slots can hold a learned pair at once.
    fn learned_capacity(&self) -> usize;

    /// Makes slot `i` an adapting identity candidate (`learned = false`)
    /// or an adapting learned one whose networks are to be written
    /// ([`CandidateSlots::network`]), with the default refinement; nothing
    /// for a slot that does not exist or a learned pair beyond the
    /// capacity.
    fn prepare(&mut self, i: usize, learned: bool);

    /// Slot `i`'s learned pair of `channel`, to be written (`None` for an
    /// identity pair).
    fn network(&mut self, i: usize, channel: Channel) -> Option<&mut LearnedFeature<T>>;

    /// Slot `i`'s online models.
    fn online(&mut self, i: usize) -> Option<&mut [RecursiveBlr<T, 2>; 2]>;
}

impl<T: Scalar, const M: usize> CandidateSlots<T> for [CandidateModel<T>; M] {
    fn slots(&self) -> usize {
        M
    }

    fn learned_capacity(&self) -> usize {
        M
    }

    fn prepare(&mut self, i: usize, learned: bool) {
        let Some(slot) = self.get_mut(i) else {
            return;
        };
        if learned {
            for feature in &mut slot.features {
                if let FeatureModel::Identity(_) = feature {
                    make_learned(feature);
                }
                if let FeatureModel::Learned(pair) = feature {
                    pair.set_refinement(Refinement::default());
                }
            }
        } else {
            slot.features = [
                FeatureModel::Identity(IdentityFeature),
                FeatureModel::Identity(IdentityFeature),
            ];
        }
        slot.adapt = true;
    }

    fn network(&mut self, i: usize, channel: Channel) -> Option<&mut LearnedFeature<T>> {
        match self.get_mut(i)?.features.get_mut(channel.index())? {
            FeatureModel::Learned(pair) => Some(pair),
            FeatureModel::Identity(_) => None,
        }
    }

    fn online(&mut self, i: usize) -> Option<&mut [RecursiveBlr<T, 2>; 2]> {
        Some(&mut self.get_mut(i)?.online)
    }
}

/// Turns an identity slot into a blank learned pair. Its own frame: the
/// pair is built on the stack first (7 kB in `f32`), which a slot that
/// holds a learned pair already never needs.
#[inline(never)]
fn make_learned<T: Scalar>(feature: &mut FeatureModel<T>) {
    *feature = FeatureModel::Learned(LearnedFeature::blank());
}
