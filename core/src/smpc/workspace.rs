//! The controller's state: the [`Smpc`] struct (its configuration, the QP,
//! the maps fixed per sample, the guess and its uncertainty, the plan) and
//! the predicted rollout it keeps along the guess.

use nalgebra::SVector;

use super::causal::Causal;
use super::config::SmpcConfig;
use super::interface::Plan;
use crate::chance::StdTightening;
use crate::qp::DenseQp;
use crate::scalar::zeros;
use crate::{Interval, Scalar, State};

/// Predicted trajectory with its projection on the path.
#[derive(Debug, Clone, Copy)]
pub(super) struct Rollout<T, const H: usize> {
    pub(super) states: [State<T>; H],
    pub(super) progress: [T; H],
    pub(super) contouring: [T; H],
    /// `∂e_c/∂p`: the normal of the segment the contouring error is
    /// measured against (not that of `path_heading`, the smoothed reference).
    pub(super) normal: [[T; 2]; H],
    pub(super) lag: [T; H],
    /// `∂e_l/∂p`: zero unless the projection is pinned.
    pub(super) lag_gradient: [[T; 2]; H],
    pub(super) path_heading: [T; H],
    /// `∂ψ/∂p = κ ∂s/∂p` of the reference heading at the projection.
    pub(super) heading_gradient: [[T; 2]; H],
    pub(super) speed_ref: [T; H],
    pub(super) turn_ref: [T; H],
}

impl<T: Scalar, const H: usize> Default for Rollout<T, H> {
    fn default() -> Self {
        Self::zeroed()
    }
}

impl<T: Scalar, const H: usize> Rollout<T, H> {
    const fn zeroed() -> Self {
        Self {
            states: [State::ZERO; H],
            progress: [T::ZERO; H],
            contouring: [T::ZERO; H],
            normal: [[T::ZERO; 2]; H],
            lag: [T::ZERO; H],
            lag_gradient: [[T::ZERO; 2]; H],
            path_heading: [T::ZERO; H],
            heading_gradient: [[T::ZERO; 2]; H],
            speed_ref: [T::ZERO; H],
            turn_ref: [T::ZERO; H],
        }
    }
}

/// The SMPC and its workspace for horizon `H` (`Z = 2H` decision variables,
/// `C = 3H` constraint rows; checked at compile time).
///
/// About 160 kB in `f64` and half that in `f32` for `H = 30`; keep it in a
/// `static` or on the heap of the host, never on a small stack.
#[derive(Debug, Clone)]
pub struct Smpc<T: Scalar, const H: usize, const Z: usize, const C: usize> {
    pub(super) config: SmpcConfig<T>,
    pub(super) qp: DenseQp<T, Z, C>,
    /// `∂v_i/∂a_v` (row `i − 1` ↔ state `i`), fixed per sample.
    pub(super) gv: Causal<T, H>,
    /// `∂ω_i/∂a_ω`.
    pub(super) gw: Causal<T, H>,
    /// `∂θ_i/∂a_ω`.
    pub(super) gth: Causal<T, H>,
    pub(super) z: SVector<T, Z>,
    pub(super) guess: Rollout<T, H>,
    pub(super) sigma: [[T; H]; 3],
    /// Tightening quantile `q` of this sample.
    pub(super) quantile: T,
    /// The configuration's `ε`, prepared for the channels' `ν` of each
    /// sample, and its Gaussian multiplier `z_{1−ε}`.
    pub(super) tightening: StdTightening,
    pub(super) gaussian_tightening: T,
    /// The last multiplier [`Smpc::quantile_for`] computed, keyed on the
    /// `ε` and both channels' `ν` it was computed for.
    pub(super) quantile_memo: Option<([T; 3], T)>,
    /// Discrete channel gains `ξ⁺ = α ξ + β a` of this sample.
    pub(super) alpha: [T; 2],
    pub(super) beta: [T; 2],
    pub(super) variance: [[T; H]; 2],
    /// Feature bounds of each stage at the current linearisation point.
    pub(super) bounds: [[Interval<T>; 2]; H],
    pub(super) plan: Plan<T, H>,
    pub(super) has_plan: bool,
    /// Samples since the plan was made (0: made at the last solve).
    pub(super) plan_age: u8,
}

/// The paper's horizon: 30 steps of both channels.
pub type Smpc30<T> = Smpc<T, 30, 60, 90>;

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
    const SIZES_MATCH: () = assert!(
        H >= 2 && Z == 2 * H && C == 3 * H,
        "Smpc needs Z = 2H and C = 3H"
    );

    /// Zero configuration and workspace, usable in a `const` context: the
    /// blank state of an unconfigured controller, given its configuration
    /// in place by [`Smpc::set_config`].
    pub(crate) const fn zeroed() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::SIZES_MATCH;
        Self {
            config: SmpcConfig::zeroed(),
            qp: DenseQp::zeroed(),
            gv: Causal::zeroed(),
            gw: Causal::zeroed(),
            gth: Causal::zeroed(),
            z: zeros(),
            guess: Rollout::zeroed(),
            sigma: [[T::ZERO; H]; 3],
            quantile: T::ZERO,
            tightening: StdTightening::zeroed(),
            gaussian_tightening: T::ZERO,
            quantile_memo: None,
            alpha: [T::ZERO; 2],
            beta: [T::ZERO; 2],
            variance: [[T::ZERO; H]; 2],
            bounds: [[Interval::ZERO; 2]; H],
            plan: Plan::zeroed(),
            has_plan: false,
            plan_age: 0,
        }
    }
}
