//! Shared fixtures of the end-to-end tests: a controller with the identity
//! feature pair and frozen online models that know a linear plant exactly,
//! on a straight line.

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{CandidateModel, Controller, ControllerConfig};
use infeat::dynamics::{ChannelLinear, Unicycle};
use infeat::input_feature::{FeatureModel, IdentityFeature};
use infeat::model_selection::SelectorConfig;
use infeat::path::Path;
use infeat::smpc::SmpcConfig;
use infeat::Interval;
use nalgebra::{SMatrix, SVector};

/// The paper's sizes with one candidate.
pub type Ctrl = Controller<f64, 1, 20, 30, 60, 90, 256>;

/// Sample time, s.
pub const DT: f64 = 0.1;
/// The controlled stop's deceleration.
pub const STOP_RATE: [f64; 2] = [1.0, 2.0];
/// The per-sample command limit.
pub const COMMAND_STEP: [f64; 2] = [0.2, 0.4];
/// The plant's speed channel `[k, -b]`.
pub const TRUE_V: [f64; 2] = [2.0, -2.0];
/// The plant's turn-rate channel `[k, -b]`.
pub const TRUE_W: [f64; 2] = [3.0, -3.0];

/// An online model frozen at `w` (tiny covariance, tiny noise).
pub fn frozen(w: [f64; 2]) -> RecursiveBlr<f64, 2> {
    let prior = NigPrior {
        mean: SVector::from(w),
        covariance: SMatrix::identity() * 1e-6,
        a: 1e3,
        b: 1e3 * 1e-3,
    };
    RecursiveBlr::new(prior, Forgetting::none()).expect("valid prior")
}

/// The identity pair with models that know the plant.
pub fn identity_candidate() -> CandidateModel<f64> {
    CandidateModel {
        features: [
            FeatureModel::Identity(IdentityFeature),
            FeatureModel::Identity(IdentityFeature),
        ],
        online: [frozen(TRUE_V), frozen(TRUE_W)],
        adapt: true,
    }
}

/// Limits, stop ramp and noise of the tests.
pub fn config() -> ControllerConfig<f64, 1> {
    ControllerConfig {
        smpc: SmpcConfig::default(),
        command_limits: [
            Interval { lo: -0.5, hi: 2.0 },
            Interval { lo: -1.2, hi: 1.2 },
        ],
        selection: SelectorConfig::default(),
        measurement_std: [0.01, 0.01, 0.005, 0.01, 0.01],
        stop_rate: STOP_RATE,
        command_step: COMMAND_STEP,
        stale_after: 3,
        innovation_clip: 0.0,
        command_latency: 0,
        anchor_strength: 0.0,
        switch_handover: Default::default(),
        feature_bounds: Default::default(),
    }
}

/// A straight line of 200 m along x.
pub fn line() -> Path<f64, 256> {
    Path::new(&[[0.0, 0.0], [200.0, 0.0]]).expect("path")
}

/// The plant the models know.
pub fn plant() -> Unicycle<f64> {
    Unicycle {
        dt: DT,
        channels: [
            ChannelLinear::new(TRUE_V[0], TRUE_V[1]),
            ChannelLinear::new(TRUE_W[0], TRUE_W[1]),
        ],
    }
}

/// A model file whose networks map everything to `value` (every
/// parameter zero but the output bias), with command limits
/// `[-0.4, 1.4]` and `[-0.9, 0.9]`: an upload that differs from a
/// fixture's models in every network.
pub fn constant_model_file(value: f64) -> Vec<u8> {
    use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
    use infeat::mlp::{FeatureMlp, Standardisation};
    use infeat::model_file::{ModelFile, OnlineRecord, ScalarKind};
    use infeat::Interval;
    let mut params = vec![0.0; 941];
    params[940] = value; // the output bias
    let net = FeatureMlp::from_params(&params, Standardisation::identity()).expect("network");
    let channel = |lo: f64, hi: f64| infeat::model_file::ChannelRecord {
        forward: net.clone(),
        inverse: net.clone(),
        limits: Interval::new(lo, hi).expect("limits"),
    };
    let prior = NigPrior {
        mean: nalgebra::Vector2::new(1.0, 0.0),
        covariance: nalgebra::Matrix2::identity(),
        a: 2.0,
        b: 0.1,
    };
    let online = OnlineRecord::of(&RecursiveBlr::new(prior, Forgetting::default()).expect("prior"));
    let file = ModelFile {
        scalar: ScalarKind::F32,
        channels: [channel(-0.4, 1.4), channel(-0.9, 0.9)],
        identity: [online; 2],
        learned: [online; 2],
    };
    let mut out = vec![0u8; infeat::model_file::file_len(ScalarKind::F32)];
    let n = file.encode(&mut out).expect("encodes");
    out.truncate(n);
    out
}
