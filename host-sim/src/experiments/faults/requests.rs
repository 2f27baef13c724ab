//! The host's requests of a scenario: bad uploads and configurations, and
//! the good one after them, framed ahead and sent on their samples.

use std::collections::VecDeque;

use infeat::protocol::message::{HostMessage, NackCode, NodeConfig, UploadCommit, UploadKind};

use infeat::mlp::FeatureMlp;
use infeat::model_file::{file_len, ModelFile, ScalarKind};

use crate::wire::preset::FIRMWARE_MODELS;

use super::bench::Bench;
use super::scenarios::{Request, Scenario};
use super::DT;

/// The messages of a whole plain upload ([`crate::wire::link::upload_messages`]),
/// with the announced CRC changed by `crc_xor` (0: the right one).
pub(super) fn upload_messages(kind: UploadKind, data: &[u8], crc_xor: u32) -> Vec<HostMessage<'_>> {
    let mut msgs = crate::wire::link::upload_messages(kind, data, None);
    if let Some(HostMessage::UploadBegin(begin)) = msgs.first_mut() {
        begin.crc ^= crc_xor;
    }
    msgs
}

/// The configurations of [`Request::ConfigOutOfRange`].
pub(super) fn bad_configs(good: &NodeConfig) -> Vec<NodeConfig> {
    let mut v = Vec::new();
    let mut c = *good;
    c.speed_limits = [c.speed_limits[1], c.speed_limits[0]];
    v.push(c);
    let mut c = *good;
    c.speed_limits[1] = f32::INFINITY;
    v.push(c);
    let mut c = *good;
    c.weights[0] = f32::NAN;
    v.push(c);
    let mut c = *good;
    c.command_step[0] = -0.2;
    v.push(c);
    let mut c = *good;
    c.stop_rate = [50.0, 50.0];
    v.push(c);
    let mut c = *good;
    c.watchdog_samples = 0;
    v.push(c);
    // Beyond the commands the model file's networks were trained on.
    let mut c = *good;
    c.speed_limits[1] *= 10.0;
    v.push(c);
    let mut c = *good;
    c.turn_rate_limits[0] *= 10.0;
    v.push(c);
    // Limits without zero: the controlled stop could not be commanded.
    let mut c = *good;
    c.speed_limits[0] = 0.3;
    v.push(c);
    v
}

/// A request being made over the samples of a run: its frames, each with
/// the sample it goes out at, and what came back.
pub(super) struct RequestPlan {
    pub(super) pending: VecDeque<(usize, Vec<u8>)>,
    /// The message whose answers count: the commit, or the configuration.
    pub(super) answered_id: u8,
    pub(super) expected: NackCode,
    /// Bad commits or configurations sent; the good one, if any, follows.
    pub(super) bad_sent: usize,
    pub(super) good_sent: bool,
    /// Answers to `answered_id` heard so far.
    pub(super) answers: usize,
    pub(super) refused: usize,
    pub(super) good_accepted: Option<bool>,
    /// The first sample of the good request: the node may change from
    /// there on.
    pub(super) good_from: usize,
}

/// Chunks a host sends per sample: about what a 115 200 baud line carries
/// beside the estimates.
pub(super) const CHUNKS_PER_SAMPLE: usize = 4;

/// Frames the scenario's request, on the samples it goes out at.
pub(super) fn plan_requests(s: &Scenario, b: &mut Bench) -> anyhow::Result<Option<RequestPlan>> {
    let sample = |at_s: f64| (at_s / DT).round() as usize;
    let mut plan = RequestPlan {
        pending: VecDeque::new(),
        answered_id: HostMessage::UploadCommit(UploadCommit {
            kind: UploadKind::Model,
        })
        .id(),
        expected: NackCode::BadChecksum,
        bad_sent: 0,
        good_sent: false,
        answers: 0,
        refused: 0,
        good_accepted: None,
        good_from: usize::MAX,
    };
    pub(super) fn put(b: &mut Bench, plan: &mut RequestPlan, at: usize, msgs: &[HostMessage<'_>]) {
        for (i, m) in msgs.iter().enumerate() {
            for f in b.frames_of(m) {
                plan.pending.push_back((at + i / CHUNKS_PER_SAMPLE, f));
            }
        }
    }
    match s.request {
        Request::None => return Ok(None),
        Request::ModelUploadCutOff { at_s } => {
            let models = other_models()?;
            let msgs = upload_messages(UploadKind::Model, &models, 0);
            // Half the chunks, then the commit: the upload is short.
            let half = msgs.len() / 2;
            let mut cut: Vec<HostMessage<'_>> = msgs[..half].to_vec();
            cut.extend(msgs.last().copied());
            put(b, &mut plan, sample(at_s), &cut);
            plan.bad_sent = 1;
            plan.good_from = sample(at_s + 5.0);
            let at = plan.good_from;
            put(b, &mut plan, at, &msgs);
            plan.good_sent = true;
        }
        Request::ModelUploadBadChecksum { at_s } => {
            let models = other_models()?;
            let msgs = upload_messages(UploadKind::Model, &models, 1);
            put(b, &mut plan, sample(at_s), &msgs);
            plan.bad_sent = 1;
        }
        Request::ConfigOutOfRange { at_s } => {
            let good = b.config_message()?;
            plan.answered_id = HostMessage::Config(good).id();
            plan.expected = NackCode::BadConfig;
            let bad = bad_configs(&good);
            for (i, c) in bad.iter().enumerate() {
                put(b, &mut plan, sample(at_s) + i, &[HostMessage::Config(*c)]);
            }
            plan.bad_sent = bad.len();
            // The good configuration after them, which must be taken.
            plan.good_from = sample(at_s) + bad.len() + 1;
            let at = plan.good_from;
            put(b, &mut plan, at, &[HostMessage::Config(good)]);
            plan.good_sent = true;
        }
    }
    Ok(Some(plan))
}

/// The firmware's model file with one weight changed (the speed channel's
/// forward output bias, by 10⁻³): an upload that is wrongly applied shows
/// in the node's networks, which the firmware's own file would not.
fn other_models() -> anyhow::Result<Vec<u8>> {
    let mut file = ModelFile::<f32>::decode(FIRMWARE_MODELS)
        .map_err(|e| anyhow::anyhow!("the firmware's model file: {e}"))?;
    let net = &mut file.channels[0].forward;
    let mut params = vec![0.0f32; FeatureMlp::<f32>::PARAMS];
    net.write_params(&mut params)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    if let Some(bias) = params.last_mut() {
        *bias += 1e-3;
    }
    net.load_params(&params)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut out = vec![0u8; file_len(ScalarKind::F32)];
    let n = file
        .encode(&mut out)
        .map_err(|e| anyhow::anyhow!("encoding the model file: {e}"))?;
    out.truncate(n);
    Ok(out)
}
