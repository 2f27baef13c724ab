//! The report's "What was run": the data, the plant, the networks, the
//! online models, the closed loop, the controller and the wall time, every
//! figure from the settings the stages used.

use crate::experiments::demo::{DemoConfig, DemoResults, Networks};
use crate::world::plant::{DriveModel, PlantConfig};

/// The lines of "What was run"; `total_s` is the demo's wall time so far.
pub fn setup_lines(results: &DemoResults, config: &DemoConfig, total_s: f64) -> Vec<String> {
    let DemoResults {
        gen,
        held_out_cfg,
        networks: Networks { model_source, .. },
        forgetting,
        course_length,
        run_cfg,
        smpc,
        ablation,
        timings,
        ..
    } = results;
    let (train_s, loop_s, beyond_s, anchor_s) = (
        timings.train_s,
        timings.loop_s,
        timings.beyond_s,
        timings.anchor_s,
    );
    let selection = infeat::node::preset::selection::<f64, 2>();
    let threshold = selection.threshold;
    vec![
        format!(
            "Training data: {} samples at 10 Hz on the `training` terrain (random command segments within v_cmd ∈ [{}, {}] m/s, ω_cmd ∈ [{}, {}] rad/s, sensor noise), seed {}.",
            gen.samples, gen.limits[0].lo, gen.limits[0].hi, gen.limits[1].lo, gen.limits[1].hi, gen.seed
        ),
        plant_line(&config.plant),
        format!(
            "Held-out data: {} samples on the same terrain, seed {}.",
            held_out_cfg.samples, held_out_cfg.seed
        ),
        format!(
            "Networks (3 → 3×20 ReLU → 1, 941 parameters each, L1 loss): {model_source} ({train_s:.1} s)."
        ),
        format!(
            "Online models: batch Bayesian linear regression on the training data for both pairs (identity and learned), its confidence tempered to the memory of the default forgetting (λ_w = {}, λ_σ = {}{}).",
            forgetting.weights,
            forgetting.noise,
            if ablation.is_empty() { "" } else { "; see the note below" }
        ),
        format!(
            "Closed loop: the test course (a loop of {course_length:.1} m: two straights joined by two half circles, counter-clockwise, starting at rest) on the `test` terrain, sensor noise {} m position, {} rad heading, {} m/s speed, {} rad/s turn rate (standard deviations), plant seed {} for the headline run ({} seeds in all, {}…{}), at most {} steps (10 Hz); the same seeds for every variant.",
            run_cfg.noise.position,
            run_cfg.noise.heading,
            run_cfg.noise.speed,
            run_cfg.noise.turn_rate,
            run_cfg.seed,
            config.repeats.max(1),
            run_cfg.seed,
            run_cfg.seed.wrapping_add(config.repeats.max(1) as u64 - 1),
            run_cfg.max_steps
        ),
        format!(
            "Controller: horizon {}, {} re-linearisations, the default SMPC weights and limits (lateral ±{} m, v ∈ [{}, {}] m/s, ω ∈ [{}, {}] rad/s, ε = {}), speed reference ≤ {} m/s; MM selects every {} samples, summing the one-step log densities of each candidate's online models as loaded, discounted by {} per sample (each sample's say capped at {} nats), with a dead band of {:.1} nats and a uniform prior; f64.",
            crate::running::closed_loop::HORIZON,
            smpc.relinearisations,
            smpc.limits.lateral,
            smpc.limits.speed.lo,
            smpc.limits.speed.hi,
            smpc.limits.turn_rate.lo,
            smpc.limits.turn_rate.hi,
            smpc.limits.epsilon,
            smpc.speed_profile.v_max(),
            selection.period,
            selection.evidence_discount,
            selection.influence_cap,
            threshold.ln_1p()
        ),
        format!(
            "Wall time: {total_s:.1} s in all ({train_s:.1} s networks, {loop_s:.1} s closed loop, {beyond_s:.1} s beyond the paper, {anchor_s:.1} s pure pursuit), this host."
        ),
    ]
}

/// The report's line on the plant, every figure from `plant`.
fn plant_line(plant: &PlantConfig) -> String {
    let (v, n) = (&plant.vehicle, &plant.sensing);
    let drive = match v.model {
        DriveModel::SkidSteer => format!(
            "the skid-steer drive (track width {} m, speed loops of gain {} /s limited to {} m/s² a track)",
            v.track_width, v.loop_gain, v.torque_limit
        ),
        DriveModel::Premise => "the premise drive (each channel exactly of the method's form)".to_owned(),
        DriveModel::Rapier => format!(
            "the Rapier rigid-body robot ({} kg on four wheels, track width {} m, wheelbase {} m, wheel speed loops of gain {} /s limited to {} m/s² a side)",
            v.rapier.mass, v.track_width, v.rapier.wheelbase, v.loop_gain, v.torque_limit
        ),
    };
    let outliers = if n.outlier_probability > 0.0 {
        format!(
            "one sample in {:.0} an outlier of {} σ",
            1.0 / n.outlier_probability,
            n.outlier_scale
        )
    } else {
        "no outliers".to_owned()
    };
    let dropouts = if n.dropout_probability > 0.0 && n.dropout_samples > 0 {
        format!(
            "one sample in {:.0} the start of a {}-sample dropout",
            1.0 / n.dropout_probability,
            n.dropout_samples
        )
    } else {
        "no dropouts".to_owned()
    };
    format!(
        "Plant: {drive}, {} sample(s) of command latency, which the controller is told (it learns each transition from the command that acted over it and plans from where the commands in flight lead); localisation noise {} m, {} rad, {} m/s, {} rad/s, {outliers}, {dropouts} (every parameter: `infeat-sim config`).",
        v.latency_samples, n.position, n.heading, n.speed, n.turn_rate
    )
}
