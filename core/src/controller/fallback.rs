//! The fallback chain's pieces: when a measurement counts as missing,
//! which step of the aged plan stands in for a fresh one, and the ramp of
//! the controlled stop once no plan reaches the present.

use super::report::MeasurementStatus;
use crate::smpc::Plan;
use crate::{Scalar, State, Twist};

/// Whether `measured` is usable: finite, and not the same as `last` (the
/// last finite measurement) for `stale_after` samples in a row, which
/// `repeats` counts.
pub(super) fn freshness<T: Scalar>(
    measured: &State<T>,
    last: &mut Option<State<T>>,
    repeats: &mut u8,
    stale_after: u8,
) -> MeasurementStatus {
    if !measured.is_finite() {
        return MeasurementStatus::NotFinite;
    }
    if *last == Some(*measured) {
        *repeats = repeats.saturating_add(1);
    } else {
        *repeats = 0;
        *last = Some(*measured);
    }
    if *repeats >= stale_after {
        MeasurementStatus::Stale(*repeats)
    } else {
        MeasurementStatus::Valid
    }
}

/// The velocity at which to invert step `age` of `plan` (aged by the SMPC
/// already), while the plan still reaches the present; `None`: nothing
/// to fall back on, stop. `measured` is `None` when the measurement is
/// missing.
pub(super) fn fallback_velocity<T: Scalar, const H: usize>(
    plan: Option<&Plan<T, H>>,
    age: u8,
    measured: Option<&State<T>>,
    command_latency: u8,
) -> Option<Twist<T>> {
    let predicted = match plan {
        Some(plan) if age >= 1 => plan.states.get(usize::from(age) - 1).map(|s| s.twist),
        _ => None,
    }?;
    // A missing measurement tells nothing of the velocity: invert at the
    // velocity the plan predicted for now. With latency the command acts
    // later, at the velocity the plan predicted for then, not at the one
    // measured now.
    Some(match measured {
        Some(m) if command_latency == 0 => m.twist,
        _ => predicted,
    })
}

/// One sample of the controlled stop: `last` (zero when none was sent)
/// ramped towards zero at `stop_rate`.
pub(super) fn stop_ramp<T: Scalar>(last: Option<[T; 2]>, stop_rate: &[T; 2], dt: T) -> [T; 2] {
    let last = last.unwrap_or([T::ZERO; 2]);
    let mut cmd = [T::ZERO; 2];
    for c in 0..2 {
        let step = stop_rate[c] * dt;
        let x = last[c];
        cmd[c] = if x > step {
            x - step
        } else if x < -step {
            x + step
        } else {
            T::ZERO
        };
    }
    cmd
}

/// The safe stand-in for a command that is not finite: `last` moved
/// towards zero at `stop_rate` for one sample.
pub(super) fn towards_zero<T: Scalar>(last: T, stop_rate: T, dt: T) -> T {
    let step = stop_rate * dt;
    last - last.max(-step).min(step)
}
