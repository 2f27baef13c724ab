//! The candidates as a controller holds them: `M` slots of online models
//! and a pool of `L` learned network pairs that the learned slots refer
//! to. An identity candidate refers to none, so a controller sized for
//! one learned candidate among two (the firmware's MM) holds one set of
//! networks, not two (15 kB in `f32`).

use super::{CandidateModel, CandidateRef, CandidateSlots, FeatureRef};
use crate::blr::RecursiveBlr;
use crate::input_feature::{FeatureModel, IdentityFeature, LearnedFeature, Refinement};
use crate::{Channel, Scalar};

/// `M` candidates whose learned pairs sit in a pool of `L` entries (one
/// entry: both channels' pairs of one learned candidate).
///
/// Fixed-size and all zero bits when blank: every slot the identity pair,
/// blank networks, zero online models.
#[derive(Debug, Clone)]
pub struct CandidatePool<T: Scalar, const M: usize, const L: usize> {
    /// The learned pairs, speed then turn rate, of up to `L` candidates.
    networks: [[LearnedFeature<T>; 2]; L],
    slots: [Slot<T>; M],
}

/// One candidate's own state: which pairs it runs, and its online models.
#[derive(Debug, Clone)]
struct Slot<T: Scalar> {
    /// Per channel: whether it runs the learned pair of pool entry
    /// `entry` (else the identity pair).
    learned: [bool; 2],
    entry: usize,
    online: [RecursiveBlr<T, 2>; 2],
    adapt: bool,
}

impl<T: Scalar> Slot<T> {
    const fn zeroed() -> Self {
        Slot {
            learned: [false; 2],
            entry: 0,
            online: [RecursiveBlr::zeroed(), RecursiveBlr::zeroed()],
            adapt: false,
        }
    }

    fn is_learned(&self) -> bool {
        self.learned[0] || self.learned[1]
    }
}

/// A candidate of a pool, its online models to be updated.
pub(crate) struct CandidateMut<'a, T: Scalar> {
    /// Speed and turn-rate input-feature model pairs.
    pub(crate) features: [FeatureRef<'a, T>; 2],
    /// Speed and turn-rate online models.
    pub(crate) online: &'a mut [RecursiveBlr<T, 2>; 2],
    /// Whether the online models learn.
    pub(crate) adapt: bool,
}

/// The pairs `slot` runs, from `networks`.
fn features_of<'a, T: Scalar, const L: usize>(
    networks: &'a [[LearnedFeature<T>; 2]; L],
    slot: &Slot<T>,
) -> [FeatureRef<'a, T>; 2] {
    let entry = networks.get(slot.entry);
    core::array::from_fn(|c| match (slot.learned[c], entry) {
        (true, Some(pair)) => FeatureRef::Learned(&pair[c]),
        _ => FeatureRef::Identity(IdentityFeature),
    })
}

impl<T: Scalar, const M: usize, const L: usize> CandidatePool<T, M, L> {
    /// Blank: every slot the identity pair with zero online models, blank
    /// networks, all zero bits (a `static` holding it stays in `.bss`).
    pub(crate) const fn zeroed() -> Self {
        CandidatePool {
            networks: [const { [LearnedFeature::blank(), LearnedFeature::blank()] }; L],
            slots: [const { Slot::zeroed() }; M],
        }
    }

    /// Candidate `i` (`i < M`).
    pub(crate) fn view(&self, i: usize) -> CandidateRef<'_, T> {
        let slot = &self.slots[i];
        CandidateRef {
            features: features_of(&self.networks, slot),
            online: &slot.online,
            adapt: slot.adapt,
        }
    }

    /// Candidate `i`, if there is one.
    pub fn get(&self, i: usize) -> Option<CandidateRef<'_, T>> {
        (i < M).then(|| self.view(i))
    }

    /// Every candidate, in order.
    pub fn refs(&self) -> [CandidateRef<'_, T>; M] {
        core::array::from_fn(|i| self.view(i))
    }

    /// Every candidate with its online models to be updated.
    pub(crate) fn iter_mut(&mut self) -> impl Iterator<Item = CandidateMut<'_, T>> {
        let CandidatePool { networks, slots } = self;
        let networks = &*networks;
        slots.iter_mut().map(move |slot| CandidateMut {
            features: features_of(networks, slot),
            adapt: slot.adapt,
            online: &mut slot.online,
        })
    }

    /// Turns the online learning of every candidate on or off.
    pub(crate) fn set_adaptation(&mut self, adapt: bool) {
        for slot in &mut self.slots {
            slot.adapt = adapt;
        }
    }

    /// Whether `candidates` fit: at most `L` of them learned.
    pub(crate) fn holds(candidates: &[CandidateModel<T>; M]) -> bool {
        candidates.iter().filter(|c| c.is_learned()).count() <= L
    }

    /// Puts `candidates` in, the `k`-th learned one in pool entry `k`;
    /// `false` (and nothing changed) when more than `L` are learned.
    pub(crate) fn set(&mut self, candidates: [CandidateModel<T>; M]) -> bool {
        if !Self::holds(&candidates) {
            return false;
        }
        let mut next = 0;
        for (slot, cand) in self.slots.iter_mut().zip(candidates) {
            let CandidateModel {
                features,
                online,
                adapt,
            } = cand;
            slot.learned = [
                features[0].depends_on_state(),
                features[1].depends_on_state(),
            ];
            slot.entry = next;
            if slot.is_learned() {
                if let Some(entry) = self.networks.get_mut(next) {
                    for (room, feature) in entry.iter_mut().zip(features) {
                        if let FeatureModel::Learned(pair) = feature {
                            *room = pair;
                        }
                    }
                }
                next += 1;
            }
            slot.online = online;
            slot.adapt = adapt;
        }
        true
    }
}

impl<T: Scalar, const M: usize, const L: usize> CandidateSlots<T> for CandidatePool<T, M, L> {
    fn slots(&self) -> usize {
        M
    }

    fn learned_capacity(&self) -> usize {
        L
    }

    fn prepare(&mut self, i: usize, learned: bool) {
        // The learned slots before `i` hold the entries before its own.
        let entry = self.slots.iter().take(i).filter(|s| s.is_learned()).count();
        let Some(slot) = self.slots.get_mut(i) else {
            return;
        };
        match (learned, self.networks.get_mut(entry)) {
            (true, Some(pair)) => {
                slot.learned = [true; 2];
                slot.entry = entry;
                for network in pair {
                    network.set_refinement(Refinement::default());
                }
            }
            (true, None) => return,
            (false, _) => slot.learned = [false; 2],
        }
        slot.adapt = true;
    }

    fn network(&mut self, i: usize, channel: Channel) -> Option<&mut LearnedFeature<T>> {
        let slot = self.slots.get(i)?;
        let c = channel.index();
        if !*slot.learned.get(c)? {
            return None;
        }
        self.networks.get_mut(slot.entry)?.get_mut(c)
    }

    fn online(&mut self, i: usize) -> Option<&mut [RecursiveBlr<T, 2>; 2]> {
        Some(&mut self.slots.get_mut(i)?.online)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model_file::ModelFile;
    use crate::preset::MODEL_FILE;

    #[test]
    fn a_pool_holds_what_its_candidates_by_value_hold() {
        let file = ModelFile::<f32>::decode(MODEL_FILE).expect("the preset file decodes");
        let want: [CandidateModel<f32>; 2] = file.candidates().expect("two").expect("valid");
        let mut pool: CandidatePool<f32, 2, 1> = CandidatePool::zeroed();
        assert!(pool.set(want.clone()));
        for (got, want) in pool.refs().iter().zip(&want) {
            assert_eq!(
                got.features,
                [&want.features[0], &want.features[1]].map(FeatureRef::from)
            );
            assert_eq!(got.online, &want.online);
            assert_eq!(got.adapt, want.adapt);
        }
        // Streamed in place, the same.
        let mut streamed: CandidatePool<f32, 2, 1> = CandidatePool::zeroed();
        let limits = ModelFile::<f32>::decode_candidates_into(MODEL_FILE, &mut streamed);
        assert!(matches!(limits, Some(Ok(_))));
        for (got, want) in streamed.refs().iter().zip(&want) {
            assert_eq!(got.features[0], want.features[0]);
            assert_eq!(got.features[1], want.features[1]);
            assert_eq!(got.online, &want.online);
        }
        // Two learned candidates do not fit one entry: nothing changes.
        let learned = want[1].clone();
        assert!(!pool.set([learned.clone(), learned]));
        assert!(!pool.view(0).features[0].depends_on_state());
        // Nor does a model file fill a pool without an entry.
        let mut none: CandidatePool<f32, 2, 0> = CandidatePool::zeroed();
        assert!(ModelFile::<f32>::decode_candidates_into(MODEL_FILE, &mut none).is_none());
        assert!(file.candidates_into(&mut none).is_none());
    }

    #[test]
    fn an_identity_candidate_takes_no_room() {
        let with = core::mem::size_of::<CandidatePool<f32, 2, 2>>();
        let without = core::mem::size_of::<CandidatePool<f32, 2, 1>>();
        assert_eq!(
            with - without,
            2 * core::mem::size_of::<LearnedFeature<f32>>()
        );
    }
}
