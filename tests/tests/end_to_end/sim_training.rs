//! End-to-end tests of the host side that makes learned input-feature pairs:
//! plant → CSV log → finite-difference tuples → forward/inverse training →
//! core networks → model file (paper Sec. III-A1/A2 and IV-B).

use std::sync::OnceLock;

use infeat::blr::{Forgetting, NigPrior};
use infeat::input_feature::{InputFeatureModel, InversionStatus, Refinement};
use infeat::{Channel, Twist};
use infeat_sim::learning::model_file::{
    file_len, FormatError, ModelFile, ModelFileError, ScalarKind,
};
use infeat_sim::learning::model_set::ModelSet;
use infeat_sim::learning::training::{
    train, NetworkRole, PairKind, TrainConfig, TrainError, TrainedModels,
};
use infeat_sim::world::dataset::{
    channel_limits, generate, ChannelData, DatasetError, GenerateConfig, Log, LogRow,
    DEFAULT_COMMAND_LIMITS,
};
use infeat_sim::world::plant::{MeasurementNoise, Terrain, Vehicle};
use nalgebra::Vector2;
use proptest::prelude::*;

/// Training data of the shared models: small so that the test stays fast in
/// the dev profile, large enough for the paper's accuracy relations.
const TRAIN_SAMPLES: usize = 10_000;

fn train_config() -> TrainConfig {
    TrainConfig {
        epochs: 30,
        inverse_epochs: 300,
        ..TrainConfig::default()
    }
}

/// The skid-steer robot with the quiet estimator (3 mm/s, no outliers or
/// dropouts) and no latency: the finite-difference targets of the default
/// visual odometry (2 cm/s at 10 Hz, about 0.3 m/s² of noise) would hide the
/// models' errors under the targets' own, and with a sample of latency the
/// logged command is not the one that acted over its transition; these
/// tests are about the training, the demo measures both effects.
fn quiet_sensing() -> MeasurementNoise {
    MeasurementNoise::quiet()
}

fn no_latency() -> Vehicle {
    Vehicle {
        latency_samples: 0,
        ..Vehicle::default()
    }
}

fn training_log() -> &'static Log {
    static LOG: OnceLock<Log> = OnceLock::new();
    LOG.get_or_init(|| {
        let config = GenerateConfig {
            samples: TRAIN_SAMPLES,
            measurement_noise: quiet_sensing(),
            vehicle: no_latency(),
            ..GenerateConfig::default()
        };
        generate(&Terrain::training(), &config).expect("training data")
    })
}

/// Held-out runs on the training terrain: another seed, so other commands
/// and other noise.
fn held_out_log() -> &'static Log {
    static LOG: OnceLock<Log> = OnceLock::new();
    LOG.get_or_init(|| {
        let config = GenerateConfig {
            samples: 2000,
            seed: 4242,
            measurement_noise: quiet_sensing(),
            vehicle: no_latency(),
            ..GenerateConfig::default()
        };
        generate(&Terrain::training(), &config).expect("held-out data")
    })
}

fn models() -> &'static TrainedModels {
    static MODELS: OnceLock<TrainedModels> = OnceLock::new();
    MODELS.get_or_init(|| train(training_log(), &train_config(), &|_| {}).expect("trains"))
}

fn row(t: f64, v: f64, omega: f64, v_cmd: f64, omega_cmd: f64) -> LogRow {
    LogRow {
        t,
        x: 0.0,
        y: 0.0,
        theta: 0.0,
        v,
        omega,
        v_cmd,
        omega_cmd,
    }
}

// ---------------------------------------------------------------- CSV

#[test]
fn csv_round_trip_is_exact_in_memory_and_on_disk() {
    let config = GenerateConfig {
        samples: 300,
        dt_jitter: 0.2,
        ..GenerateConfig::default()
    };
    let log = generate(&Terrain::test(), &config).expect("generates");
    let mut bytes = Vec::new();
    log.write_csv_to(&mut bytes).expect("writes");
    let text = String::from_utf8(bytes.clone()).expect("utf-8");
    assert_eq!(
        text.lines().next(),
        Some("t,x,y,theta,v,omega,v_cmd,omega_cmd")
    );
    assert_eq!(Log::read_csv_from(bytes.as_slice()).expect("reads"), log);

    let path = std::env::temp_dir().join(format!("infeat-sim-log-{}.csv", std::process::id()));
    log.write_csv(&path).expect("writes file");
    let back = Log::read_csv(&path);
    let _ = std::fs::remove_file(&path);
    assert_eq!(back.expect("reads file"), log);
}

#[test]
fn csv_columns_are_found_by_name_and_extras_ignored() {
    let text = "\
# a comment line
omega_cmd, v_cmd ,battery,t,x,y,theta,v,omega
0.1,1.0,48.0,0.0,0,0,0,0.0,0.0
0.2,1.2,47.9,0.1,0.01,0,0,0.05,0.02
";
    let log = Log::read_csv_from(text.as_bytes()).expect("reads");
    assert_eq!(log.len(), 2);
    assert_eq!(log.rows()[1], {
        let mut r = row(0.1, 0.05, 0.02, 1.2, 0.2);
        r.x = 0.01;
        r
    });
}

fn read_err(text: &str) -> DatasetError {
    match Log::read_csv_from(text.as_bytes()) {
        Ok(_) => panic!("accepted malformed CSV:\n{text}"),
        Err(e) => e,
    }
}

const HEADER: &str = "t,x,y,theta,v,omega,v_cmd,omega_cmd\n";

#[test]
fn malformed_csv_is_rejected_with_its_line() {
    let e = read_err("t,x,y,theta,v,omega,v_cmd\n0,0,0,0,0,0,0\n");
    assert!(matches!(&e, DatasetError::MissingColumns(c) if c == &["omega_cmd"]));
    assert!(e.to_string().contains("omega_cmd"));

    let e = read_err("t,t,x,y,theta,v,omega,v_cmd,omega_cmd\n");
    assert!(matches!(e, DatasetError::DuplicateColumn("t")));

    let e = read_err(&format!("{HEADER}0,0,0,0,0,0,0,0\n0.1,0,0,0,fast,0,0,0\n"));
    assert!(
        matches!(&e, DatasetError::Malformed { line: 3, column: "v", value } if value == "fast"),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("line 3:"), "{e}");

    let e = read_err(&format!("{HEADER}0,0,0,0,0,0,0,0\n0.1,0,0,0,0,NaN,0,0\n"));
    assert!(
        matches!(
            e,
            DatasetError::NonFinite {
                line: 3,
                column: "omega"
            }
        ),
        "{e:?}"
    );
    let e = read_err(&format!("{HEADER}0,0,0,0,0,0,0,inf\n"));
    assert!(
        matches!(
            e,
            DatasetError::NonFinite {
                line: 2,
                column: "omega_cmd"
            }
        ),
        "{e:?}"
    );

    let e = read_err(&format!(
        "{HEADER}0,0,0,0,0,0,0,0\n0.1,0,0,0,0,0,0,0\n0.1,0,0,0,0,0,0,0\n"
    ));
    assert!(
        matches!(e, DatasetError::NonMonotoneTime { line: 4, t, previous } if t == 0.1 && previous == 0.1),
        "{e:?}"
    );
    assert!(e.to_string().contains("line 4"), "{e}");

    let e = read_err(&format!("{HEADER}0,0,0,0,0,0,0,0\n0.1,0,0,0,0,0\n"));
    assert!(
        matches!(e, DatasetError::Csv { line: Some(3), .. }),
        "{e:?}"
    );
    assert!(e.to_string().contains("line 3"), "{e}");

    // Rows given directly are checked the same way, lines as in the file.
    let e = Log::new(vec![
        row(0.0, 0.0, 0.0, 0.0, 0.0),
        row(-1.0, 0.0, 0.0, 0.0, 0.0),
    ])
    .expect_err("time goes back");
    assert!(matches!(e, DatasetError::NonMonotoneTime { line: 3, .. }));
}

// ---------------------------------------------------------------- tuples

#[test]
fn finite_differences_use_each_rows_own_interval_and_command() {
    let log = Log::new(vec![
        row(0.0, 0.0, 0.0, 1.0, 0.5),
        row(0.1, 0.1, 0.05, 1.2, -0.5),
        row(0.35, 0.2, 0.0, 0.0, 0.0),
    ])
    .expect("valid");
    let tr = log.transitions();
    assert_eq!(tr.len(), 2);
    assert!((tr[0].dt - 0.1).abs() < 1e-15);
    assert!((tr[0].rate.v - 1.0).abs() < 1e-12);
    assert!((tr[0].rate.omega - 0.5).abs() < 1e-12);
    assert_eq!(tr[0].command, Twist { v: 1.0, omega: 0.5 });
    assert!((tr[1].dt - 0.25).abs() < 1e-15);
    assert!((tr[1].rate.v - 0.4).abs() < 1e-12);
    assert!((tr[1].rate.omega + 0.2).abs() < 1e-12);

    let turn = ChannelData::from_log(&log, Channel::TurnRate);
    let s = turn.samples[1];
    assert_eq!(s.inputs(), [0.1, 0.05, -0.5]);
    assert_eq!(s.own(Channel::TurnRate), 0.05);
    assert_eq!(s.rate, tr[1].rate.omega);
}

#[test]
fn noise_free_finite_differences_track_the_plants_mean_rate() {
    let mut terrain = Terrain::training();
    terrain.speed.noise_std = 0.0;
    terrain.turn_rate.noise_std = 0.0;
    let config = GenerateConfig {
        samples: 500,
        measurement_noise: MeasurementNoise::none(),
        vehicle: Vehicle::premise(),
        dt: 0.01,
        ..GenerateConfig::default()
    };
    let log = generate(&terrain, &config).expect("generates");
    for t in log.transitions() {
        let mean = terrain.mean_rates(&t.twist, &t.command);
        // Over 10 ms the rate changes by at most about 0.5 · |ξ''| · dt.
        assert!((t.rate.v - mean.v).abs() < 0.2, "{t:?} vs {mean:?}");
        assert!((t.rate.omega - mean.omega).abs() < 0.2, "{t:?} vs {mean:?}");
    }
}

// ---------------------------------------------------------------- training

/// The forward models against the best constant on held-out runs of the
/// skid-steer robot. Bounds: p75 below 0.6× and p95 below 0.65× the
/// constant's. Measured when chosen (seed 4242): speed 0.34× / 0.34×, turn
/// rate 0.51× / 0.53×. On the premise plant the turn-rate model reached
/// about 0.3× at p95; here the turn rate's acceleration also depends on the
/// tracks' own speeds (the loops' state) and on the speed command through
/// the torque limit, which the model's inputs `(v, ω, ω_cmd)` do not see.
#[test]
fn trained_forward_model_clearly_beats_a_constant_on_held_out_runs() {
    let accuracy = models().evaluate(held_out_log());
    for (name, a) in [("speed", accuracy.speed), ("turn rate", accuracy.turn_rate)] {
        // Every transition but those across a localisation dropout.
        assert_eq!(a.samples, held_out_log().transitions().len());
        assert!(a.samples > 1950);
        assert!(
            a.forward.p75 < 0.6 * a.constant_predictor.p75
                && a.forward.p95 < 0.65 * a.constant_predictor.p95,
            "{name}: forward {:?} vs constant {:?}",
            a.forward,
            a.constant_predictor
        );
        // Close to the process-noise floor (σ ≈ 0.1: median |η| ≈ 0.067).
        assert!(a.forward.p50 < 0.1, "{name}: {:?}", a.forward);
    }
}

/// Paper Sec. IV-B: the round-trip error is "approximately an order of
/// magnitude" below the forward error (its speed figures: 10.5× at the
/// median, 8.2× at the 75th percentile). This small, fast training gets
/// about 10×; the default training on 25 042 samples about 17×.
#[test]
fn inverse_round_trip_is_about_an_order_of_magnitude_below_the_forward_error() {
    let accuracy = models().evaluate(held_out_log());
    for (name, a) in [("speed", accuracy.speed), ("turn rate", accuracy.turn_rate)] {
        assert!(
            a.round_trip.p50 * 8.0 < a.forward.p50 && a.round_trip.p75 * 5.0 < a.forward.p75,
            "{name}: round trip {:?} vs forward {:?}",
            a.round_trip,
            a.forward
        );
        // The inverse recovers the command to millimetres per second.
        assert!(a.inverse.p50 < 0.01, "{name}: {:?}", a.inverse);
    }
    // The validation-split figures say the same.
    let v = models().accuracy();
    for a in [v.speed, v.turn_rate] {
        assert!(a.round_trip.p50 * 8.0 < a.forward.p50, "{v:?}");
    }
}

#[test]
fn exported_core_networks_reproduce_the_trainers_predictions() {
    for channel in Channel::ALL {
        let trained = models().channel(channel);
        for s in ChannelData::from_log(held_out_log(), channel)
            .samples
            .iter()
            .take(500)
        {
            let x = s.inputs();
            let f = trained.forward.predict(&x);
            assert!((f - trained.forward_mlp.forward(&x)).abs() <= 1e-9);
            let xi = [s.v, s.omega, f];
            assert!(
                (trained.inverse.predict(&xi) - trained.inverse_mlp.forward(&xi)).abs() <= 1e-9
            );
        }
        assert_eq!(trained.forward.params().len(), 941);
    }
}

/// The monotonicity penalty keeps `f` increasing in `u`, so the core's
/// bracketed inversion reproduces almost every logged feature exactly; where
/// a flat, saturated stretch near a limit still dips, the command saturates
/// with a residual far below the forward error.
#[test]
fn learned_pair_recovers_commands_through_the_core_inversion() {
    for channel in Channel::ALL {
        let pair = models().channel(channel).learned_feature();
        let interval = channel_limits(&DEFAULT_COMMAND_LIMITS, channel).expect("valid limits");
        let samples = ChannelData::from_log(held_out_log(), channel).samples;
        let mut converged = 0;
        let mut worst: f64 = 0.0;
        for s in &samples {
            let xi = Twist {
                v: s.v,
                omega: s.omega,
            };
            let feature = pair.feature(&xi, s.command);
            let inv = pair.command(&xi, feature, &interval);
            assert!(interval.contains(inv.command));
            if inv.status == InversionStatus::Converged {
                converged += 1;
                assert!(inv.residual.abs() <= 1e-9, "{inv:?}");
            }
            worst = worst.max(inv.residual.abs());
        }
        assert!(
            converged * 100 >= samples.len() * 99,
            "{channel:?}: {converged} of {} converged",
            samples.len()
        );
        assert!(worst < 0.01, "{channel:?}: worst residual {worst}");
    }
}

#[test]
fn batch_regression_pairs_have_the_papers_regressors() {
    let data = ChannelData::from_log(training_log(), Channel::Speed);
    let trained = models().channel(Channel::Speed);
    let identity = trained.blr_samples(&data, PairKind::Identity);
    let learned = trained.blr_samples(&data, PairKind::Learned);
    assert_eq!(identity.len(), data.samples.len());
    assert!(identity.len() > TRAIN_SAMPLES * 97 / 100);
    let s = data.samples[17];
    assert_eq!(identity[17], ([s.command, s.v], s.rate));
    assert_eq!(
        learned[17],
        ([trained.forward_mlp.forward(&s.inputs()), s.v], s.rate)
    );

    // On the training terrain ξ' ≈ ξ'^f, so the batch regression of ξ' on
    // [ξ'^f, ξ] gives w ≈ [1, 0] and σ near the process noise (Sec. IV-B).
    let prior = NigPrior::isotropic(Vector2::zeros(), 100.0, 2.0, 0.01).expect("valid prior");
    let blr = trained
        .initial_blr(&data, PairKind::Learned, prior, Forgetting::none())
        .expect("fits");
    let w = blr.weights();
    assert!((w[0] - 1.0).abs() < 0.1 && w[1].abs() < 0.1, "w = {w:?}");
    let sigma = blr.noise_variance().sqrt();
    assert!(sigma > 0.05 && sigma < 0.2, "σ = {sigma}");
    // The identity pair explains the data worse: a larger noise estimate.
    let identity_blr = trained
        .initial_blr(&data, PairKind::Identity, prior, Forgetting::none())
        .expect("fits");
    assert!(identity_blr.noise_variance() > 2.0 * blr.noise_variance());
}

#[test]
fn training_is_deterministic_and_the_same_on_one_or_two_threads() {
    let config = GenerateConfig {
        samples: 300,
        seed: 8,
        ..GenerateConfig::default()
    };
    let log = generate(&Terrain::snow(), &config).expect("generates");
    let tc = TrainConfig {
        epochs: 2,
        inverse_epochs: 2,
        ..TrainConfig::default()
    };
    let reports = std::sync::Mutex::new(Vec::new());
    let parallel = train(&log, &tc, &|r| {
        if let Ok(mut v) = reports.lock() {
            v.push((r.channel, r.role, r.epoch));
        }
    })
    .expect("trains");
    let sequential = train(
        &log,
        &TrainConfig {
            parallel: false,
            ..tc.clone()
        },
        &|_| {},
    )
    .expect("trains");
    assert_eq!(parallel, sequential);
    let reports = reports.into_inner().expect("not poisoned");
    assert_eq!(reports.len(), 8);
    assert!(reports.contains(&(Channel::TurnRate, NetworkRole::Inverse, 2)));
    assert_eq!(parallel.speed.history.len(), 4);
}

#[test]
fn training_rejects_bad_settings_and_too_little_data() {
    let log = Log::new(
        (0..5)
            .map(|k| row(k as f64 * 0.1, 0.0, 0.0, 0.0, 0.0))
            .collect(),
    )
    .expect("valid");
    assert!(matches!(
        train(&log, &TrainConfig::default(), &|_| {}),
        Err(TrainError::TooFewSamples { got: 4, .. })
    ));
    let bad = TrainConfig {
        validation_fraction: 0.0,
        ..TrainConfig::default()
    };
    assert!(matches!(
        train(training_log(), &bad, &|_| {}),
        Err(TrainError::InvalidConfig(_))
    ));
}

// ---------------------------------------------------------------- model file

fn model_set() -> &'static ModelSet {
    static SET: OnceLock<ModelSet> = OnceLock::new();
    SET.get_or_init(|| {
        ModelSet::new(
            models().clone(),
            training_log(),
            DEFAULT_COMMAND_LIMITS,
            Forgetting::default(),
        )
        .expect("online models fit")
    })
}

fn model_file(scalar: ScalarKind) -> ModelFile {
    ModelFile::from_models(model_set(), scalar).expect("builds")
}

const F32_LEN: usize = 15_432;

#[test]
fn model_file_round_trips_in_f64_exactly_and_in_f32_to_rounding() {
    let file = model_file(ScalarKind::F64);
    let bytes = file.to_bytes().expect("encodes");
    assert_eq!(bytes.len(), file_len(ScalarKind::F64));
    let back = ModelFile::from_bytes(&bytes).expect("decodes");
    assert_eq!(back, file);
    assert_eq!(back.speed.forward, models().speed.forward_mlp);

    let small = model_file(ScalarKind::F32);
    let bytes32 = small.to_bytes().expect("encodes");
    assert_eq!(bytes32.len(), F32_LEN);
    let back32 = ModelFile::from_bytes(&bytes32).expect("decodes");
    // Re-encoding a decoded f32 file gives the same bytes.
    assert_eq!(back32.to_bytes().expect("encodes"), bytes32);
    let pair = back32
        .channel(Channel::TurnRate)
        .learned_feature::<f32>(Refinement::default())
        .expect("casts");
    for s in ChannelData::from_log(held_out_log(), Channel::TurnRate)
        .samples
        .iter()
        .take(200)
    {
        let exact = models().turn_rate.forward_mlp.forward(&s.inputs());
        let device = pair.feature(
            &Twist {
                v: s.v as f32,
                omega: s.omega as f32,
            },
            s.command as f32,
        );
        assert!((device as f64 - exact).abs() < 1e-4, "{device} vs {exact}");
    }
    assert_eq!(back32.speed.limits.hi, 1.6f32 as f64);

    let path = std::env::temp_dir().join(format!("infeat-sim-models-{}.ifm", std::process::id()));
    file.save(&path).expect("saves");
    let loaded = ModelFile::load(&path);
    let _ = std::fs::remove_file(&path);
    assert_eq!(loaded.expect("loads"), file);
}

#[test]
fn model_file_rejects_damaged_files_with_clear_errors() {
    let bytes = model_file(ScalarKind::F32).to_bytes().expect("encodes");

    let mut flipped = bytes.clone();
    flipped[5000] ^= 0x10;
    let e = ModelFile::from_bytes(&flipped).expect_err("corrupt");
    assert!(
        matches!(e, ModelFileError::Format(FormatError::CrcMismatch { .. })),
        "{e:?}"
    );
    assert!(e.to_string().contains("corrupt"));

    let mut bad_crc = bytes.clone();
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 1;
    assert!(matches!(
        ModelFile::from_bytes(&bad_crc),
        Err(ModelFileError::Format(FormatError::CrcMismatch { .. }))
    ));

    assert!(matches!(
        ModelFile::from_bytes(&bytes[..bytes.len() - 1]),
        Err(ModelFileError::Format(FormatError::WrongLength {
            expected: F32_LEN,
            got: 15_431
        }))
    ));
    assert!(matches!(
        ModelFile::from_bytes(&bytes[..10]),
        Err(ModelFileError::Format(FormatError::TooShort { len: 10 }))
    ));
    let mut magic = bytes.clone();
    magic[0] = b'X';
    assert!(matches!(
        ModelFile::from_bytes(&magic),
        Err(ModelFileError::Format(FormatError::BadMagic(_)))
    ));
    let mut kind = bytes.clone();
    kind[6] = 9;
    assert!(matches!(
        ModelFile::from_bytes(&kind),
        Err(ModelFileError::Format(FormatError::UnknownScalarKind(9)))
    ));

    // A NaN parameter behind a valid checksum is still refused.
    let mut nan = bytes.clone();
    let first_param = 12 + 4 + 2 * 4 + 8 * 4;
    nan[first_param..first_param + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let body = nan.len() - 4;
    let crc = crc32(&nan[..body]);
    nan[body..].copy_from_slice(&crc.to_le_bytes());
    let e = ModelFile::from_bytes(&nan).expect_err("NaN");
    assert!(
        matches!(
            e,
            ModelFileError::Format(FormatError::InvalidNetwork {
                channel: Channel::Speed,
                role: NetworkRole::Forward,
                ..
            })
        ),
        "{e:?}"
    );
}

/// Decoding in place gives what `decode` gives; a file refused late (a NaN
/// in the last parameter of the turn-rate channel's inverse network,
/// behind a valid checksum) leaves the target as it was, where writing as
/// it reads would have left the speed channel's networks in it.
#[test]
fn a_file_decoded_in_place_is_whole_or_untouched() {
    type Format = infeat::model_file::ModelFile<f64>;
    let bytes = model_file(ScalarKind::F32).to_bytes().expect("encodes");
    let whole = Format::decode(&bytes).expect("decodes");
    let mut target = Format::empty();
    target.decode_into(&bytes).expect("decodes in place");
    assert_eq!(target, whole);

    let mut late = bytes.clone();
    let body = late.len() - 4;
    // Header 12, a channel record 4 + 2·4 + 2·(8 + 941)·4 = 7604 bytes.
    let last_param = 12 + 2 * 7604 - 4;
    late[last_param..last_param + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let crc = crc32(&late[..body]);
    late[body..].copy_from_slice(&crc.to_le_bytes());
    let mut untouched = Format::empty();
    let e = untouched.decode_into(&late).expect_err("NaN");
    assert!(
        matches!(
            e,
            FormatError::InvalidNetwork {
                channel: Channel::TurnRate,
                role: NetworkRole::Inverse,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(untouched, Format::empty());
    // And a decoded file stays what it was.
    let mut kept = whole.clone();
    assert!(kept.decode_into(&late).is_err());
    assert_eq!(kept, whole);
}

/// The file carries the initial online models: a node needs nothing else.
/// They survive the trip (f64 exactly), a version-1 file (networks only) is
/// refused with an error that says what to do, and an invalid online model
/// behind a valid checksum is refused.
#[test]
fn model_file_carries_the_initial_online_models() {
    let file = model_file(ScalarKind::F64);
    let back = ModelFile::from_bytes(&file.to_bytes().expect("encodes")).expect("decodes");
    let set = ModelSet::from_model_file(&back).expect("a model set from the file alone");
    for c in 0..2 {
        let (a, b) = (&model_set().identity_online[c], &set.identity_online[c]);
        assert_eq!(a.posterior().mean, b.posterior().mean);
        assert_eq!(a.posterior().a, b.posterior().a);
        assert_eq!(a.forgetting(), b.forgetting());
        assert_eq!(a.guards(), b.guards());
        assert_eq!(
            model_set().learned_online[c].posterior().mean,
            set.learned_online[c].posterior().mean
        );
    }

    let mut v1 = model_file(ScalarKind::F32).to_bytes().expect("encodes");
    v1[4] = 1;
    let e = ModelFile::from_bytes(&v1).expect_err("version 1");
    assert!(matches!(
        e,
        ModelFileError::Format(FormatError::UnsupportedVersion(1))
    ));
    assert!(e.to_string().contains("retrain"), "{e}");

    // a ≤ 1 in the first online record (identity, speed), CRC fixed up.
    let mut bad = model_file(ScalarKind::F32).to_bytes().expect("encodes");
    let online = 12 + 2 * (4 + 1900 * 4);
    let a_at = online + 4 + 5 * 4;
    bad[a_at..a_at + 4].copy_from_slice(&0.5f32.to_le_bytes());
    let body = bad.len() - 4;
    let crc = crc32(&bad[..body]);
    bad[body..].copy_from_slice(&crc.to_le_bytes());
    let e = ModelFile::from_bytes(&bad).expect_err("a <= 1");
    assert!(
        matches!(
            e,
            ModelFileError::Format(FormatError::InvalidOnlineModel {
                channel: Channel::Speed,
                ..
            })
        ),
        "{e:?}"
    );
}

/// CRC-32/ISO-HDLC, bit by bit: an independent reference for the file's
/// checksum.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn sample_file_bytes() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| model_file(ScalarKind::F32).to_bytes().expect("encodes"))
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(64))]

    #[test]
    fn any_single_bit_flip_is_rejected(pos in 0usize..F32_LEN, bit in 0u8..8) {
        let mut bytes = sample_file_bytes().to_vec();
        bytes[pos] ^= 1 << bit;
        prop_assert!(ModelFile::from_bytes(&bytes).is_err());
    }

    #[test]
    fn decoding_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
        let _ = ModelFile::from_bytes(&bytes);
        let mut framed = sample_file_bytes().to_vec();
        framed.truncate(bytes.len() * 200);
        prop_assert!(ModelFile::from_bytes(&framed).is_err());
    }
}

// ---------------------------------------------------------------- plant

#[test]
fn test_terrain_dynamics_differ_from_the_training_terrain() {
    let xi = Twist { v: 0.8, omega: 0.3 };
    let cmd = Twist { v: 1.2, omega: 0.6 };
    let train = Terrain::training().mean_rates(&xi, &cmd);
    let test = Terrain::test().mean_rates(&xi, &cmd);
    assert!((train.v - test.v).abs() > 0.05, "{train:?} vs {test:?}");
    assert!(
        (train.omega - test.omega).abs() > 0.05,
        "{train:?} vs {test:?}"
    );
    for name in Terrain::PRESETS {
        let t = Terrain::preset(name).expect("preset");
        assert_eq!(t.name, name);
        t.validate().expect("valid preset");
    }
    assert_eq!(Terrain::preset("moon"), None);
}
