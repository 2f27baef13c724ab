//! The speed on the straights of the headline runs, and whether the
//! frozen model of the DNN run explains DNN's speed: the numbers of the
//! report's note on speed.

use infeat::smpc::SmpcConfig;

use crate::learning::model_set::ModelSet;
use crate::running::closed_loop::{StepRecord, Variant};
use crate::world::plant::{DriveModel, PlantConfig, Terrain};

use super::variants::{straight_speed, VariantRun};

/// One variant's speed on the straights of the headline run (the samples
/// at which the course's speed reference is at its cap).
#[derive(Debug, Clone, PartialEq)]
pub struct StraightSpeed {
    /// `"BLR"`, `"DNN"`, `"BLR-DNN"` or `"MM"`.
    pub variant: String,
    /// Mean true speed, m/s (NaN without a straight sample).
    pub mean: f64,
    /// Largest true speed, m/s.
    pub max: f64,
    /// Share of the straight samples whose speed command was at its upper
    /// limit (within 1 mm/s).
    pub command_at_limit: f64,
    /// The run's M-RMSE of speed, m/s.
    pub m_rmse_v: f64,
}

/// What the frozen model of the DNN run says at DNN's straight speed under
/// full speed command, beside the two terrains' true mean acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrozenModelCheck {
    /// DNN's mean true speed on the straights, m/s.
    pub speed: f64,
    /// The full speed command, m/s.
    pub command: f64,
    /// The learned forward model's feature there, m/s².
    pub feature: f64,
    /// DNN's frozen online model's predicted acceleration there, m/s².
    pub frozen_prediction: f64,
    /// The training terrain's true mean acceleration there, m/s².
    pub training_truth: f64,
    /// The test terrain's true mean acceleration there, m/s².
    pub test_truth: f64,
}

/// Everything the report's note on speed states, as plain numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedNoteInput {
    /// The course's speed reference on the straights, m/s.
    pub reference: f64,
    /// Relative excess over the reference that counts as overspeed (0.05 =
    /// 5 %).
    pub overspeed_tolerance: f64,
    /// Difference between a model's predicted and the true acceleration
    /// below which the note calls them in agreement, m/s².
    pub agreement_tolerance: f64,
    /// Every variant's straight speed.
    pub runs: Vec<StraightSpeed>,
    /// The frozen (DNN) model at DNN's straight speed, when DNN ran.
    pub frozen: Option<FrozenModelCheck>,
    /// Adapting variants' online models at the end of their runs: their
    /// predicted acceleration at the same point as
    /// [`SpeedNoteInput::frozen`].
    pub adapted: Vec<(String, f64)>,
}

/// The speed note's numbers for the headline `runs`.
pub fn speed_note_input(
    runs: &[VariantRun],
    models: &ModelSet,
    smpc: &SmpcConfig<f64>,
    plant: &PlantConfig,
) -> SpeedNoteInput {
    let cap = smpc.speed_profile.v_max();
    let u_max = models.limits[0].hi;
    let runs_in: Vec<StraightSpeed> = runs
        .iter()
        .map(|r| {
            let straight: Vec<&StepRecord> = r
                .records
                .iter()
                .zip(&r.analysis.samples)
                .filter(|(_, s)| s.speed_ref >= cap - 1e-9)
                .map(|(rec, _)| rec)
                .collect();
            let n = straight.len();
            StraightSpeed {
                variant: r.variant.name().to_owned(),
                mean: straight_speed(&r.records, &r.analysis, cap),
                max: straight
                    .iter()
                    .map(|x| x.state.twist.v)
                    .fold(f64::NAN, f64::max),
                command_at_limit: straight
                    .iter()
                    .filter(|x| x.report.command.v >= u_max - 1e-3)
                    .count() as f64
                    / n.max(1) as f64,
                m_rmse_v: r.analysis.summary.m_rmse_v,
            }
        })
        .collect();
    let frozen = runs_in
        .iter()
        .find(|r| r.variant == Variant::Dnn.name())
        .filter(|r| r.mean.is_finite())
        // The terrains' true mean acceleration at a speed and command is a
        // closed form of the premise model only; the skid-steer drive's
        // depends on its tracks' state too.
        .filter(|_| plant.vehicle.model == DriveModel::Premise)
        .map(|dnn| {
            let v = dnn.mean;
            let feature = models.learned[0].forward().forward(&[v, 0.0, u_max]);
            let rate = |t: Terrain| {
                t.mean_rates(
                    &infeat::Twist { v, omega: 0.0 },
                    &infeat::Twist {
                        v: u_max,
                        omega: 0.0,
                    },
                )
                .v
            };
            let w = models.learned_online[0].weights();
            FrozenModelCheck {
                speed: v,
                command: u_max,
                feature,
                frozen_prediction: w[0] * feature + w[1] * v,
                training_truth: rate(plant.terrains.training.clone()),
                test_truth: rate(plant.terrains.test.clone()),
            }
        });
    // The adapted models at the end of the single-model adapting runs (MM's
    // active model changes, so it is left out).
    let adapted = frozen.map_or_else(Vec::new, |f| {
        runs.iter()
            .filter(|r| matches!(r.variant, Variant::Blr | Variant::BlrDnn))
            .filter_map(|r| {
                let w = r.records.last()?.online[0];
                let phi = if r.variant == Variant::Blr {
                    f.command
                } else {
                    f.feature
                };
                Some((r.variant.name().to_owned(), w[0] * phi + w[1] * f.speed))
            })
            .collect()
    });
    SpeedNoteInput {
        reference: cap,
        overspeed_tolerance: 0.05,
        agreement_tolerance: 0.1,
        runs: runs_in,
        frozen,
        adapted,
    }
}
