//! The command limits: every command lies within the limits and within
//! `command_step` of the last one, and the SMPC's feature bounds are the
//! features those windows reach, stage by stage.

use super::config::{
    ControllerConfig, ControllerError, FeatureBounds, MAX_COMMAND_LATENCY, UNBOUNDED_FEATURE,
};
use super::fallback::towards_zero;
use super::report::StepReport;
use crate::candidate::FeatureRef;
use crate::input_feature::{InputFeatureModel, Inversion};
use crate::smpc::{Plan, StageBounds};
use crate::{Interval, Scalar, State, Twist};

/// The commands allowed `samples` samples from now: the limits, within
/// `samples · step` of the last command (none known: the limits).
fn command_window<T: Scalar>(
    limits: &Interval<T>,
    step: T,
    last: Option<T>,
    samples: usize,
) -> Interval<T> {
    let Some(last) = last else {
        return *limits;
    };
    let reach = step * T::of(samples as f64);
    // `last` lies within the limits, so the window is never empty.
    Interval {
        lo: limits.lo.max(last - reach),
        hi: limits.hi.min(last + reach),
    }
}

/// The features of `plan` at step `index` inverted into commands through
/// `features` at the velocity `xi` and clamped into `limits`; the features
/// and the inverse residuals go to `report`.
pub(super) fn invert<T: Scalar, const H: usize>(
    plan: &Plan<T, H>,
    index: usize,
    features: &[FeatureRef<'_, T>; 2],
    xi: &Twist<T>,
    limits: &[Interval<T>; 2],
    report: &mut StepReport<T>,
) -> [T; 2] {
    let mut cmd = [T::ZERO; 2];
    // Channels 0 (speed) and 1 (turn rate), enumerated so that the
    // optimiser can bound the index.
    for (c, slot) in cmd.iter_mut().enumerate() {
        let a = plan.features[c][index.min(H - 1)];
        let inv: Inversion<T> = features[c].command(xi, a, &limits[c]);
        *slot = limits[c].clamp(inv.command);
        report.features[c] = a;
        report.inversion_residual[c] = inv.residual;
    }
    cmd
}

/// The SMPC's feature bounds: at stage `i`, the features the active
/// candidate reaches with commands in the stage's window (`(i + 1)` command
/// steps around the last command, within the limits) at the velocity the
/// stage starts from.
#[derive(Debug)]
pub(super) struct CommandWindows<'a, T: Scalar> {
    features: &'a [FeatureRef<'a, T>; 2],
    limits: [Interval<T>; 2],
    step: [T; 2],
    last: Option<[T; 2]>,
}

impl<T: Scalar> StageBounds<T> for CommandWindows<'_, T> {
    fn bounds(&self, stage: usize, xi: &Twist<T>) -> [Interval<T>; 2] {
        core::array::from_fn(|c| {
            let window = command_window(
                &self.limits[c],
                self.step[c],
                self.last.map(|l| l[c]),
                stage + 1,
            );
            self.features[c].reachable(xi, &window)
        })
    }

    // The windows do not depend on the velocity: the bounds move with it
    // as the features at the windows' ends do.
    fn state_lipschitz(&self) -> Option<[[T; 2]; 2]> {
        Some([
            self.features[0].state_lipschitz()?,
            self.features[1].state_lipschitz()?,
        ])
    }
}

impl<'a, T: Scalar> CommandWindows<'a, T> {
    /// The windows of `config` around `last` (`None`: the limits alone),
    /// in the features of the pairs `features`.
    pub(super) fn new<const M: usize>(
        features: &'a [FeatureRef<'a, T>; 2],
        config: &ControllerConfig<T, M>,
        last: Option<[T; 2]>,
    ) -> Self {
        CommandWindows {
            features,
            limits: config.command_limits,
            step: config.command_step,
            last,
        }
    }

    /// The first stage's feature bounds and the per-stage bounds the SMPC
    /// takes under `choice`, for a plan starting at velocity `start`.
    pub(super) fn for_smpc(
        &self,
        choice: FeatureBounds,
        start: &Twist<T>,
    ) -> ([Interval<T>; 2], Option<&dyn StageBounds<T>>) {
        match choice {
            FeatureBounds::CommandAware => {
                (self.bounds(0, start), Some(self as &dyn StageBounds<T>))
            }
            FeatureBounds::Unbounded => {
                let wide = T::of(UNBOUNDED_FEATURE);
                (
                    [Interval {
                        lo: -wide,
                        hi: wide,
                    }; 2],
                    None,
                )
            }
        }
    }
}

/// The commands sent, newest first, as far back as the latency reaches.
#[derive(Debug, Clone, Copy)]
pub(super) struct CommandLog<T> {
    /// The last command sent, whatever the measurement was.
    last: Option<[T; 2]>,
    /// `sent[0]` is `last`; zero before the first.
    sent: [[T; 2]; MAX_COMMAND_LATENCY + 1],
}

impl<T: Scalar> CommandLog<T> {
    /// Nothing sent yet.
    pub(super) const fn new() -> Self {
        CommandLog {
            last: None,
            sent: [[T::ZERO; 2]; MAX_COMMAND_LATENCY + 1],
        }
    }

    /// The last command sent.
    pub(super) fn last(&self) -> Option<[T; 2]> {
        self.last
    }

    /// New limits must hold the last command: the next command must lie
    /// both within them and within `command_step` of the last, which an
    /// interval leaving the last command outside may not allow. Narrow the
    /// limits as the robot slows, or stop first (the stop ramp ends at
    /// zero, which every valid limits hold).
    pub(super) fn check_limits(&self, limits: &[Interval<T>; 2]) -> Result<(), ControllerError> {
        match self.last {
            Some(last) if !(limits[0].contains(last[0]) && limits[1].contains(last[1])) => Err(
                ControllerError::InvalidConfig("command limits must hold the last command"),
            ),
            _ => Ok(()),
        }
    }

    /// The last command, or before the first one the measured velocity
    /// (clamped into `limits`) standing in for it (`None` without either).
    pub(super) fn last_or(
        &self,
        measured: Option<&State<T>>,
        limits: &[Interval<T>; 2],
    ) -> Option<[T; 2]> {
        self.last.or_else(|| {
            measured.map(|m| [limits[0].clamp(m.twist.v), limits[1].clamp(m.twist.omega)])
        })
    }

    /// `cmd` made sendable: a NaN component becomes the stop ramp's value,
    /// then each is clamped into the limits and within `command_step` of
    /// the last command.
    pub(super) fn limit<const M: usize>(
        &self,
        measured: Option<&State<T>>,
        cmd: [T; 2],
        config: &ControllerConfig<T, M>,
    ) -> [T; 2] {
        let last = self.last_or(measured, &config.command_limits);
        let dt = config.smpc.dt;
        let mut out = [T::ZERO; 2];
        for c in 0..2 {
            let x = if cmd[c].finite() {
                cmd[c]
            } else {
                // Towards zero at the stop rate: the safe value.
                towards_zero(last.map_or(T::ZERO, |l| l[c]), config.stop_rate[c], dt)
            };
            out[c] = command_window(
                &config.command_limits[c],
                config.command_step[c],
                last.map(|l| l[c]),
                1,
            )
            .clamp(x);
        }
        out
    }

    /// Records `out` as sent and returns the command that acts over the
    /// coming interval, the one sent `latency` samples ago.
    pub(super) fn send(&mut self, out: [T; 2], latency: u8) -> [T; 2] {
        self.last = Some(out);
        self.sent.rotate_right(1);
        self.sent[0] = out;
        self.sent[usize::from(latency).min(MAX_COMMAND_LATENCY)]
    }

    /// The `latency` commands sent but not acting yet, newest first.
    pub(super) fn pending(&self, latency: u8) -> &[[T; 2]] {
        &self.sent[..usize::from(latency).min(MAX_COMMAND_LATENCY)]
    }
}
