//! Forward and inverse input-feature models (paper Sec. III-A1/A2, eq. 9 and
//! 20–23).
//!
//! Per channel (speed or turn rate) the command `u` acts on the dynamics only
//! through the *input feature* `ξ'^f = f(ξ, u)` (eq. 20–21, with
//! `ξ = [v, ω]`); the SMPC optimises `ξ'^f` and, once per sample, the inverse
//! `u = f⁻¹(ξ, ξ'^f)` (eq. 9, 22–23) turns the optimal feature back into a
//! command. [`InputFeatureModel`] is that pair for one channel:
//!
//! * [`IdentityFeature`]: feature = command; the paper's "BLR" baseline.
//! * [`LearnedFeature`]: a forward [`FeatureMlp`] on `[v, ω, u]` and an
//!   inverse [`FeatureMlp`] on `[v, ω, ξ'^f]`. The inverse network only gives
//!   the initial guess: [`LearnedFeature::command`] refines it by a safeguarded
//!   Newton iteration on the forward network (see below), so the command it
//!   returns reproduces the requested feature to a tolerance whenever that
//!   feature is reachable, however rough the learned inverse is.
//! * [`FeatureModel`]: either of the two, as an enum, so that the controller
//!   can hold several candidate pairs without allocation.
//!
//! # Inversion
//!
//! `command(ξ, a, limits)` solves `g(u) = f(ξ, u) − a = 0` for `u` in the
//! command limits `[lo, hi]`:
//!
//! 1. `f` is evaluated at both limits. If `a` lies outside the interval
//!    between `f(lo)` and `f(hi)` (by more than the tolerance) the command is
//!    the limit whose feature is nearer to `a`, with `saturated = true` and
//!    [`InversionStatus::Saturated`].
//! 2. Otherwise `[lo, hi]` brackets a root (the ReLU network is continuous in
//!    `u`). Starting from the inverse network's guess clamped into the limits,
//!    Newton steps on `g` with the analytic slope `∂f/∂u` are taken while they
//!    stay strictly inside the shrinking bracket and shrink the step fast
//!    enough; otherwise the bracket is bisected (the `rtsafe` scheme of
//!    *Numerical Recipes*). On a piecewise-linear ReLU network a Newton step
//!    lands exactly on the root of the current linear piece, so a few
//!    iterations usually suffice.
//! 3. It stops when `|g| ≤ tolerance · max(1, |a|)`
//!    ([`InversionStatus::Converged`]) or after
//!    [`Refinement::max_iterations`] steps ([`InversionStatus::NotConverged`]),
//!    returning the best command seen (smallest `|g|`).
//!
//! Every command returned lies inside `limits` whenever `limits` is a valid
//! interval; `residual` is always `f(ξ, command) − a` as evaluated.
//!
//! # Reachable features and monotonicity
//!
//! [`InputFeatureModel::reachable`] is the interval between the features at
//! the two command limits, which is the whole reachable set when `f` is
//! monotone in `u` (the paper's invertibility assumption). For a map that is
//! not monotone, continuity still makes every feature in that interval
//! reachable (and the bracketed solver finds a command for it), but features
//! beyond it reached only inside `(lo, hi)` are treated as unreachable: the
//! reported set is a conservative *subset*, and such targets saturate at the
//! nearer limit.
//!
//! # Invalid input
//!
//! Nothing here panics. A non-finite state or feature, or `limits` that are
//! not a valid interval (non-finite ends or `lo > hi`, i.e. not as
//! [`Interval::new`] would build it), gives [`InversionStatus::InvalidInput`]
//! with the *safe command*: the point of `limits` nearest to zero (zero
//! commands stop the robot), or zero itself when `limits` is invalid. A
//! forward network that overflows at the limits gives
//! [`InversionStatus::ModelNotFinite`] with the same safe command. In both
//! cases `residual` may be NaN. `reachable` returns the degenerate interval
//! `[0, 0]` for such input.
//!
//! # Example
//!
//! ```
//! use infeat::input_feature::{FeatureModel, IdentityFeature, InputFeatureModel, InversionStatus};
//! use infeat::{Interval, Twist};
//!
//! let model: FeatureModel<f64> = FeatureModel::Identity(IdentityFeature);
//! let xi = Twist { v: 1.0, omega: 0.0 };
//! let limits = Interval::new(-1.5, 1.5).unwrap();
//!
//! let inv = model.command(&xi, 0.7, &limits);
//! assert_eq!((inv.command, inv.status), (0.7, InversionStatus::Converged));
//!
//! let inv = model.command(&xi, 2.0, &limits);
//! assert!(inv.saturated && inv.command == 1.5);
//!
//! let inv = model.command(&xi, f64::NAN, &limits);
//! assert_eq!((inv.command, inv.status), (0.0, InversionStatus::InvalidInput));
//! ```

use crate::mlp::{FeatureMlp, MlpError, Standardisation};
use crate::scalar::{fmax, fmin};
use crate::state::{Interval, Twist};
use crate::Scalar;

/// A forward and inverse input-feature model for one channel.
pub trait InputFeatureModel<T: Scalar> {
    /// The forward map `ξ'^f = f(ξ, u)`.
    fn feature(&self, xi: &Twist<T>, u: T) -> T;

    /// The forward map's value and its slope `∂f/∂u`.
    fn feature_and_slope(&self, xi: &Twist<T>, u: T) -> (T, T);

    /// The inverse: the command inside `limits` producing `feature` at the
    /// state `xi`, with the residual reported (see the [module docs](self)).
    fn command(&self, xi: &Twist<T>, feature: T, limits: &Interval<T>) -> Inversion<T>;

    /// The features reachable with commands inside `limits` at the state
    /// `xi` (exact for maps monotone in `u`, a subset otherwise; `[0, 0]`
    /// for invalid input).
    fn reachable(&self, xi: &Twist<T>, limits: &Interval<T>) -> Interval<T>;

    /// Lipschitz constants `[L_v, L_ω]` of the feature in the state: for
    /// every command `u`, `|f(ξ', u) − f(ξ, u)| ≤ L_v |v' − v| + L_ω |ω' −
    /// ω|` (and so for both ends of [`Self::reachable`]), up to rounding;
    /// `None` when the model gives none.
    fn state_lipschitz(&self) -> Option<[T; 2]> {
        None
    }
}

/// Why an inversion stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InversionStatus {
    /// The residual is within the tolerance.
    Converged,
    /// The feature is not reachable inside the limits: the command is the
    /// limit whose feature is nearest.
    Saturated,
    /// The iteration cap was reached first: the command is the best one seen,
    /// its residual above the tolerance.
    NotConverged,
    /// Non-finite state or feature, or invalid limits: the command is the
    /// safe command (see the [module docs](self)).
    InvalidInput,
    /// The forward model gave a non-finite feature: the command is the safe
    /// command.
    ModelNotFinite,
}

/// Result of [`InputFeatureModel::command`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inversion<T> {
    /// The command: inside the limits whenever they are valid.
    pub command: T,
    /// `f(ξ, command) − feature`, as evaluated (NaN possible only for invalid
    /// input or a non-finite model).
    pub residual: T,
    /// Refinement steps taken (Newton or bisection), at most
    /// [`Refinement::max_iterations`].
    pub iterations: u8,
    /// The feature lies outside the reachable set: the command is at a limit.
    pub saturated: bool,
    /// Why it stopped.
    pub status: InversionStatus,
}

/// The command inside `limits` nearest to zero, or zero for invalid limits.
#[inline]
fn safe_command<T: Scalar>(limits: &Interval<T>) -> T {
    if is_valid(limits) {
        limits.clamp(T::ZERO)
    } else {
        T::ZERO
    }
}

#[inline]
fn is_valid<T: Scalar>(limits: &Interval<T>) -> bool {
    limits.lo.finite() && limits.hi.finite() && limits.lo <= limits.hi
}

#[inline]
fn degenerate<T: Scalar>() -> Interval<T> {
    Interval {
        lo: T::ZERO,
        hi: T::ZERO,
    }
}

/// The identity pair: feature = command, inverse = clamp to the limits (the
/// paper's "BLR" baseline, which feeds the raw commands to the online model).
///
/// Exact, so no tolerance: any feature beyond the limits saturates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IdentityFeature;

impl<T: Scalar> InputFeatureModel<T> for IdentityFeature {
    #[inline]
    fn feature(&self, _xi: &Twist<T>, u: T) -> T {
        u
    }

    #[inline]
    fn feature_and_slope(&self, _xi: &Twist<T>, u: T) -> (T, T) {
        (u, T::ONE)
    }

    fn command(&self, xi: &Twist<T>, feature: T, limits: &Interval<T>) -> Inversion<T> {
        if !xi.is_finite() || !feature.finite() || !is_valid(limits) {
            let command = safe_command(limits);
            return Inversion {
                command,
                residual: command - feature,
                iterations: 0,
                saturated: false,
                status: InversionStatus::InvalidInput,
            };
        }
        let command = limits.clamp(feature);
        let saturated = command != feature;
        Inversion {
            command,
            residual: command - feature,
            iterations: 0,
            saturated,
            status: if saturated {
                InversionStatus::Saturated
            } else {
                InversionStatus::Converged
            },
        }
    }

    fn reachable(&self, xi: &Twist<T>, limits: &Interval<T>) -> Interval<T> {
        if xi.is_finite() && is_valid(limits) {
            *limits
        } else {
            degenerate()
        }
    }
    fn state_lipschitz(&self) -> Option<[T; 2]> {
        Some([T::ZERO; 2])
    }
}

/// Plain Newton steps tried from the inverse network's guess before the
/// safeguarded search.
const FAST_NEWTON_STEPS: u8 = 2;

/// Settings of the Newton refinement in [`LearnedFeature::command`].
///
/// Always valid: the tolerance is finite and positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement<T> {
    max_iterations: u8,
    tolerance: T,
}

impl<T: Scalar> Refinement<T> {
    /// Default iteration cap.
    pub const DEFAULT_MAX_ITERATIONS: u8 = 8;

    /// The default tolerance, `4096 ε` of `T` (about `9e-13` in `f64`,
    /// `5e-4` in `f32`): well above the rounding noise of a [`FeatureMlp`]
    /// with moderate weights, well below the paper's inverse errors.
    pub fn default_tolerance() -> T {
        T::of(4096.0) * T::EPSILON
    }

    /// At most `max_iterations` refinement steps; converged when
    /// `|f(ξ, u) − a| ≤ tolerance · max(1, |a|)`. `None` unless `tolerance`
    /// is finite and positive.
    pub fn new(max_iterations: u8, tolerance: T) -> Option<Self> {
        (tolerance.finite() && tolerance > T::ZERO).then_some(Self {
            max_iterations,
            tolerance,
        })
    }

    /// The iteration cap (0: only the clamped network guess).
    #[inline]
    pub fn max_iterations(&self) -> u8 {
        self.max_iterations
    }

    /// The tolerance, relative to `max(1, |feature|)`.
    #[inline]
    pub fn tolerance(&self) -> T {
        self.tolerance
    }

    #[inline]
    fn tolerance_at(&self, feature: T) -> T {
        self.tolerance * fmax(feature.abs(), T::ONE)
    }
}

impl<T: Scalar> Default for Refinement<T> {
    fn default() -> Self {
        Self {
            max_iterations: Self::DEFAULT_MAX_ITERATIONS,
            tolerance: Self::default_tolerance(),
        }
    }
}

/// A learned pair: forward network `f(v, ω, u)` and inverse network
/// `f⁻¹(v, ω, ξ'^f)`, both [`FeatureMlp`], with the inverse refined on the
/// forward network (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedFeature<T: Scalar> {
    forward: FeatureMlp<T>,
    inverse: FeatureMlp<T>,
    refinement: Refinement<T>,
}

/// A command candidate and its residual.
#[derive(Clone, Copy)]
struct Probe<T> {
    u: T,
    g: T,
}

impl<T: Scalar> LearnedFeature<T> {
    /// The pair from its two networks: `forward` takes `[v, ω, u]`, `inverse`
    /// takes `[v, ω, feature]`.
    pub fn new(forward: FeatureMlp<T>, inverse: FeatureMlp<T>, refinement: Refinement<T>) -> Self {
        Self {
            forward,
            inverse,
            refinement,
        }
    }

    /// All zero bits — zero networks, zero standardisation, no refinement
    /// iterations —, not a usable pair: the blank an unconfigured
    /// controller holds and a model file is read into (which sets every
    /// value).
    pub(crate) const fn blank() -> Self {
        Self {
            forward: FeatureMlp::zeroed(Standardisation::zeroed()),
            inverse: FeatureMlp::zeroed(Standardisation::zeroed()),
            refinement: Refinement {
                max_iterations: 0,
                tolerance: T::ZERO,
            },
        }
    }

    /// Both networks, forward then inverse, to be written in place.
    pub(crate) fn networks_mut(&mut self) -> (&mut FeatureMlp<T>, &mut FeatureMlp<T>) {
        (&mut self.forward, &mut self.inverse)
    }

    /// The forward network.
    #[inline]
    pub fn forward(&self) -> &FeatureMlp<T> {
        &self.forward
    }

    /// The inverse network.
    #[inline]
    pub fn inverse(&self) -> &FeatureMlp<T> {
        &self.inverse
    }

    /// The refinement settings.
    #[inline]
    pub fn refinement(&self) -> &Refinement<T> {
        &self.refinement
    }

    /// Replaces the refinement settings.
    #[inline]
    pub fn set_refinement(&mut self, refinement: Refinement<T>) {
        self.refinement = refinement;
    }

    /// The inverse network's output alone, unclamped and unrefined (for
    /// measuring the learned inverse's accuracy, paper Sec. IV-B).
    #[inline]
    pub fn raw_inverse(&self, xi: &Twist<T>, feature: T) -> T {
        self.inverse.forward(&[xi.v, xi.omega, feature])
    }

    /// The same pair in another scalar type (e.g. `f64`-trained, `f32` on the
    /// device) with refinement settings for that type; fails when a network
    /// parameter does not survive the conversion.
    pub fn cast<U: Scalar>(
        &self,
        refinement: Refinement<U>,
    ) -> Result<LearnedFeature<U>, MlpError> {
        Ok(LearnedFeature {
            forward: self.forward.cast()?,
            inverse: self.inverse.cast()?,
            refinement,
        })
    }

    fn probe(&self, xi: &Twist<T>, u: T, feature: T) -> Probe<T> {
        Probe {
            u,
            g: self.feature(xi, u) - feature,
        }
    }

    fn failed(
        &self,
        xi: &Twist<T>,
        feature: T,
        limits: &Interval<T>,
        status: InversionStatus,
    ) -> Inversion<T> {
        let command = safe_command(limits);
        Inversion {
            command,
            residual: self.feature(xi, command) - feature,
            iterations: 0,
            saturated: false,
            status,
        }
    }
}

impl<T: Scalar> InputFeatureModel<T> for LearnedFeature<T> {
    #[inline]
    fn feature(&self, xi: &Twist<T>, u: T) -> T {
        self.forward.forward(&[xi.v, xi.omega, u])
    }

    #[inline]
    fn feature_and_slope(&self, xi: &Twist<T>, u: T) -> (T, T) {
        let (y, grad) = self.forward.forward_with_gradient(&[xi.v, xi.omega, u]);
        (y, grad[2])
    }

    fn command(&self, xi: &Twist<T>, feature: T, limits: &Interval<T>) -> Inversion<T> {
        if !xi.is_finite() || !feature.finite() || !is_valid(limits) {
            return self.failed(xi, feature, limits, InversionStatus::InvalidInput);
        }
        let tol = self.refinement.tolerance_at(feature);
        // Fast path: a trained inverse lands near the answer, and a ReLU
        // network is piecewise linear in u, so a plain Newton step or two
        // usually finish the job. A point inside the limits whose residual
        // meets the tolerance is a verified answer; anything else falls
        // through to the safeguarded search below.
        let guess = self.raw_inverse(xi, feature);
        if guess.finite() && limits.contains(guess) {
            let mut u = guess;
            let steps = self.refinement.max_iterations.min(FAST_NEWTON_STEPS);
            for iterations in 0..=steps {
                // A Newton iterate usually lands exactly (one linear piece),
                // so check it with a plain forward pass and pay for the
                // slope only when another step is needed.
                let g = self.feature(xi, u) - feature;
                if !g.finite() {
                    break;
                }
                if g.abs() <= tol {
                    return Inversion {
                        command: u,
                        residual: g,
                        iterations,
                        saturated: false,
                        status: InversionStatus::Converged,
                    };
                }
                if iterations == steps {
                    break;
                }
                // The slope from a difference quotient over 1e-4 of the
                // command range: exact within one linear piece of a ReLU
                // network and a third of the reverse-mode gradient's cost. A
                // kink inside the step only costs another iteration.
                let h = T::of(1e-4) * (limits.hi - limits.lo);
                let u2 = if u + h <= limits.hi { u + h } else { u - h };
                let slope = (self.feature(xi, u2) - feature - g) / (u2 - u);
                let next = u - g / slope;
                if !next.finite() || !limits.contains(next) {
                    break;
                }
                u = next;
            }
        }
        let at_lo = self.probe(xi, limits.lo, feature);
        let at_hi = self.probe(xi, limits.hi, feature);
        if !at_lo.g.finite() || !at_hi.g.finite() {
            return self.failed(xi, feature, limits, InversionStatus::ModelNotFinite);
        }
        let mut best = if at_lo.g.abs() <= at_hi.g.abs() {
            at_lo
        } else {
            at_hi
        };
        let done = |p: Probe<T>, iterations: u8, saturated: bool, status| Inversion {
            command: p.u,
            residual: p.g,
            iterations,
            saturated,
            status,
        };
        if best.g.abs() <= tol {
            return done(best, 0, false, InversionStatus::Converged);
        }
        let outside =
            (at_lo.g > T::ZERO && at_hi.g > T::ZERO) || (at_lo.g < T::ZERO && at_hi.g < T::ZERO);
        if outside {
            return done(best, 0, true, InversionStatus::Saturated);
        }

        // Bracket oriented so that g(below) < 0 < g(above); either may be the
        // larger command.
        let (mut below, mut above) = if at_lo.g < T::ZERO {
            (limits.lo, limits.hi)
        } else {
            (limits.hi, limits.lo)
        };

        let mut u = if guess.finite() {
            limits.clamp(guess)
        } else {
            T::of(0.5) * limits.lo + T::of(0.5) * limits.hi
        };
        let (f_u, mut slope) = self.feature_and_slope(xi, u);
        let mut g = f_u - feature;
        if !g.finite() {
            return done(best, 0, false, InversionStatus::ModelNotFinite);
        }
        if g.abs() < best.g.abs() {
            best = Probe { u, g };
        }

        let half = T::of(0.5);
        let mut step_before_last = (limits.hi - limits.lo).abs();
        let mut last_step = step_before_last;
        let mut iterations = 0u8;
        while best.g.abs() > tol && iterations < self.refinement.max_iterations {
            if g < T::ZERO {
                below = u;
            } else {
                above = u;
            }
            let (left, right) = if below <= above {
                (below, above)
            } else {
                (above, below)
            };
            let newton = u - g / slope;
            // Non-finite `newton` (zero slope) fails the comparison too.
            let newton_inside = newton > left && newton < right;
            let newton_fast = (T::of(2.0) * g).abs() <= (step_before_last * slope).abs();
            step_before_last = last_step;
            let next = if newton_inside && newton_fast {
                newton
            } else {
                // Clamped, because halving can round a subnormal outside.
                fmin(fmax(half * left + half * right, left), right)
            };
            last_step = (next - u).abs();
            if next == u {
                // The bracket is at floating-point resolution.
                break;
            }
            u = next;
            let (f_u, s) = self.feature_and_slope(xi, u);
            g = f_u - feature;
            slope = s;
            iterations += 1;
            if !g.finite() {
                return done(best, iterations, false, InversionStatus::ModelNotFinite);
            }
            if g.abs() < best.g.abs() {
                best = Probe { u, g };
            }
        }
        let status = if best.g.abs() <= tol {
            InversionStatus::Converged
        } else {
            InversionStatus::NotConverged
        };
        done(best, iterations, false, status)
    }

    fn reachable(&self, xi: &Twist<T>, limits: &Interval<T>) -> Interval<T> {
        if !xi.is_finite() || !is_valid(limits) {
            return degenerate();
        }
        let [f_lo, f_hi] = self
            .forward
            .forward_pair(&[xi.v, xi.omega, T::ZERO], [limits.lo, limits.hi]);
        if !f_lo.finite() || !f_hi.finite() {
            return degenerate();
        }
        Interval {
            lo: fmin(f_lo, f_hi),
            hi: fmax(f_lo, f_hi),
        }
    }
    fn state_lipschitz(&self) -> Option<[T; 2]> {
        let [l_v, l_omega, _] = self.forward.input_lipschitz();
        Some([l_v, l_omega])
    }
}

/// One candidate input-feature pair: identity or learned. An enum rather
/// than a trait object so that the controller holds several without
/// allocation.
#[derive(Debug, Clone, PartialEq)]
pub enum FeatureModel<T: Scalar> {
    /// A learned forward/inverse network pair. (First, so that a blank
    /// pair is all zero bits and an unconfigured controller's `static`
    /// stays in `.bss`.)
    Learned(LearnedFeature<T>),
    /// Feature = command (the "BLR" baseline).
    Identity(IdentityFeature),
}

impl<T: Scalar> FeatureModel<T> {
    /// Whether the feature depends on the state `ξ` as well as the command
    /// (a learned pair does; the identity pair's feature is the command).
    /// A state-dependent feature carries the state's measurement noise into
    /// a regressor, through `∂f/∂ξ`, beside the state regressor itself.
    pub fn depends_on_state(&self) -> bool {
        matches!(self, FeatureModel::Learned(_))
    }

    /// The same model in another scalar type; `refinement` is used for a
    /// learned pair (see [`LearnedFeature::cast`]).
    pub fn cast<U: Scalar>(&self, refinement: Refinement<U>) -> Result<FeatureModel<U>, MlpError> {
        Ok(match self {
            FeatureModel::Identity(id) => FeatureModel::Identity(*id),
            FeatureModel::Learned(l) => FeatureModel::Learned(l.cast(refinement)?),
        })
    }
}

impl<T: Scalar> From<IdentityFeature> for FeatureModel<T> {
    fn from(m: IdentityFeature) -> Self {
        FeatureModel::Identity(m)
    }
}

impl<T: Scalar> From<LearnedFeature<T>> for FeatureModel<T> {
    fn from(m: LearnedFeature<T>) -> Self {
        FeatureModel::Learned(m)
    }
}

impl<T: Scalar> InputFeatureModel<T> for FeatureModel<T> {
    #[inline]
    fn feature(&self, xi: &Twist<T>, u: T) -> T {
        match self {
            FeatureModel::Identity(m) => m.feature(xi, u),
            FeatureModel::Learned(m) => m.feature(xi, u),
        }
    }

    #[inline]
    fn feature_and_slope(&self, xi: &Twist<T>, u: T) -> (T, T) {
        match self {
            FeatureModel::Identity(m) => m.feature_and_slope(xi, u),
            FeatureModel::Learned(m) => m.feature_and_slope(xi, u),
        }
    }

    #[inline]
    fn command(&self, xi: &Twist<T>, feature: T, limits: &Interval<T>) -> Inversion<T> {
        match self {
            FeatureModel::Identity(m) => m.command(xi, feature, limits),
            FeatureModel::Learned(m) => m.command(xi, feature, limits),
        }
    }

    #[inline]
    fn reachable(&self, xi: &Twist<T>, limits: &Interval<T>) -> Interval<T> {
        match self {
            FeatureModel::Identity(m) => m.reachable(xi, limits),
            FeatureModel::Learned(m) => m.reachable(xi, limits),
        }
    }
    fn state_lipschitz(&self) -> Option<[T; 2]> {
        match self {
            FeatureModel::Identity(m) => m.state_lipschitz(),
            FeatureModel::Learned(m) => m.state_lipschitz(),
        }
    }
}
