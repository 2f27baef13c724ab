//! What changes the controller: uploads (a path, a model file, a
//! configuration) applied when complete, checked and, with an upload key,
//! authentic; and the plain configuration message.

use super::setup::{model_file_crc, Node};
use crate::controller::{Controller, ControllerConfig};
use crate::model_file::{ModelFile, ModelFileError};
use crate::protocol::auth::{AuthError, KEY_LEN, TAG_LEN};
use crate::protocol::message::{
    NackCode, NodeConfig, UploadBegin, UploadChunk, UploadKind, Variant,
};
use crate::protocol::{path_upload_len, path_waypoints};
use crate::smpc::CostWeights;
use crate::{Interval, Scalar};

impl<
        T: Scalar,
        const M: usize,
        const W: usize,
        const H: usize,
        const Z: usize,
        const C: usize,
        const P: usize,
        const U: usize,
        const L: usize,
    > Node<T, M, W, H, Z, C, P, U, L>
{
    /// Sets the pre-shared upload key (`None`: none) and the counter of the
    /// last upload accepted under it (the next must be above it).
    ///
    /// With a key, path, model and configuration uploads are applied only
    /// with an authenticated commit ([`crate::protocol::auth`]); plain
    /// commits and the plain configuration message are refused. Without
    /// one (the default), plain uploads are applied and an
    /// authenticated commit is refused with [`NackCode::Unsupported`].
    ///
    /// The counter protects against replay only as long as it is not
    /// forgotten: a board that keeps its key across reboots must persist
    /// [`Node::upload_counter`] after every accepted upload (e.g. in
    /// flash) and pass it back here at boot; a node that boots with 0 again
    /// takes every upload recorded since the key was set. The node does
    /// not store anything itself.
    pub fn set_upload_key(&mut self, key: Option<[u8; KEY_LEN]>, last_counter: u32) {
        self.auth.set_key(key, last_counter);
    }

    /// Whether an upload key is set.
    pub fn upload_key_set(&self) -> bool {
        self.auth.is_keyed()
    }

    /// The counter of the last authentic upload, applied or refused for
    /// its content (or the one [`Node::set_upload_key`] set): what a board
    /// persists.
    pub fn upload_counter(&self) -> u32 {
        self.auth.last_counter()
    }

    /// The configuration message that sets the node as it is (in `f32`):
    /// a host's starting point for a change, and what the description
    /// reads back. Its variant is [`Variant::Adaptive`] when every
    /// candidate learns, [`Variant::Fixed`] when none does, else
    /// [`Variant::AsBuilt`].
    pub fn config_message(&self) -> NodeConfig {
        let c = self.controller.config();
        let f = |x: T| x.to_f64() as f32;
        let [v, w] = c.command_limits;
        let candidates = self.controller.candidates();
        let variant = if candidates.iter().all(|c| c.adapt) {
            Variant::Adaptive
        } else if candidates.iter().all(|c| !c.adapt) {
            Variant::Fixed
        } else {
            Variant::AsBuilt
        };
        NodeConfig {
            speed_limits: limits_f32(&v),
            turn_rate_limits: limits_f32(&w),
            command_step: c.command_step.map(f),
            stop_rate: c.stop_rate.map(f),
            weights: c.smpc.weights.to_array().map(f),
            measurement_std: c.measurement_std.map(f),
            innovation_clip: f(c.innovation_clip),
            anchor_strength: f(c.anchor_strength),
            stale_after: c.stale_after,
            watchdog_samples: self.settings.watchdog_samples,
            variant,
            latency_samples: c.command_latency,
        }
    }

    /// An upload's begin: refused at once (code 9) when the node cannot
    /// hold what it announces, a path of more waypoints than it holds
    /// among it.
    pub(super) fn on_begin(&mut self, b: &UploadBegin, now: u64) -> Result<(), NackCode> {
        let most = match b.kind {
            UploadKind::Path => path_upload_len(P).min(U),
            UploadKind::Model => U,
            UploadKind::Config => NodeConfig::LEN.min(U),
        };
        if usize::try_from(b.length).map_or(true, |l| l > most) {
            self.upload.abort();
            return Err(NackCode::TooLarge);
        }
        self.upload_touched_us = now;
        self.upload.begin(b)
    }

    /// A chunk of the upload in progress, unless it expired.
    pub(super) fn on_chunk(&mut self, c: &UploadChunk<'_>, now: u64) -> Result<(), NackCode> {
        self.expire_upload(now);
        self.upload.chunk(c)?;
        self.upload_touched_us = now;
        Ok(())
    }

    /// Drops the upload in progress when no begin or chunk of it came for
    /// [`NodeSettings::upload_timeout_us`](super::NodeSettings).
    pub(super) fn expire_upload(&mut self, now: u64) {
        let timeout = self.settings.upload_timeout_us;
        if timeout > 0 && now.saturating_sub(self.upload_touched_us) > timeout {
            self.upload.abort();
        }
    }

    /// The configuration message: with an upload key, configuration comes
    /// only as an authenticated upload, so that it cannot go around the
    /// key.
    pub(super) fn on_plain_config(&mut self, c: &NodeConfig) -> Result<(), NackCode> {
        if self.auth.is_keyed() {
            self.stats.auth_missing = self.stats.auth_missing.saturating_add(1);
            return Err(NackCode::Unauthenticated);
        }
        self.on_config(c)
    }

    fn on_config(&mut self, c: &NodeConfig) -> Result<(), NackCode> {
        let interval = |v: [f32; 2]| {
            Interval::new(T::of(f64::from(v[0])), T::of(f64::from(v[1]))).ok_or(NackCode::BadConfig)
        };
        let of = |v: f32| T::of(f64::from(v));
        if c.watchdog_samples == 0 {
            return Err(NackCode::BadConfig);
        }
        let mut config: ControllerConfig<T, M> = *self.controller.config();
        config.command_limits = [interval(c.speed_limits)?, interval(c.turn_rate_limits)?];
        // Beyond the trained commands the networks extrapolate.
        let within = |l: &Interval<T>, t: &Interval<T>| t.lo <= l.lo && l.hi <= t.hi;
        if !(within(&config.command_limits[0], &self.trained_limits[0])
            && within(&config.command_limits[1], &self.trained_limits[1]))
        {
            return Err(NackCode::BadConfig);
        }
        config.command_step = c.command_step.map(of);
        config.stop_rate = c.stop_rate.map(of);
        config.smpc.weights = CostWeights::from_array(c.weights.map(of));
        config.measurement_std = c.measurement_std.map(of);
        config.innovation_clip = of(c.innovation_clip);
        config.anchor_strength = of(c.anchor_strength);
        config.stale_after = c.stale_after;
        config.command_latency = c.latency_samples;
        self.controller
            .set_config(config)
            .map_err(|_| NackCode::BadConfig)?;
        self.settings.watchdog_samples = c.watchdog_samples;
        match c.variant {
            Variant::AsBuilt => {}
            Variant::Fixed => self.controller.set_adaptation(false),
            Variant::Adaptive => self.controller.set_adaptation(true),
        }
        Ok(())
    }

    /// Ends the upload: checked whole (length, CRC), then authenticated
    /// (before anything of it is decoded), then applied. An authentic
    /// upload uses up its counter at once, applied or not: one refused for
    /// the moment (limits that do not hold the last command, say) must not
    /// stay valid for a recorder to replay later, when it would apply.
    pub(super) fn on_commit(
        &mut self,
        kind: UploadKind,
        proof: Option<(u32, &[u8; TAG_LEN])>,
    ) -> Result<(), NackCode> {
        if proof.is_some() && !self.auth.is_keyed() {
            // Without a key no tag can be checked: refused whatever the
            // upload's state, which ends as at any commit.
            self.upload.abort();
            return Err(NackCode::Unsupported);
        }
        let data = self.upload.commit(kind)?;
        if let Err(e) = self.auth.check(kind, proof, data) {
            let count = match e {
                AuthError::Missing => &mut self.stats.auth_missing,
                AuthError::BadTag => &mut self.stats.auth_bad_tag,
                AuthError::Replayed => &mut self.stats.auth_replayed,
                AuthError::NoKey => return Err(e.nack_code()),
            };
            *count = count.saturating_add(1);
            return Err(e.nack_code());
        }
        if let Some((counter, _)) = proof {
            self.auth.accept(counter);
        }
        match kind {
            UploadKind::Path => {
                let waypoints = path_waypoints(data).map_err(|_| NackCode::BadContent)?;
                self.controller
                    .set_path_from(waypoints)
                    .map_err(|_| NackCode::BadContent)?;
                self.path_uploaded = true;
            }
            UploadKind::Model => {
                Self::load_model_upload(&mut self.controller, data)?;
                self.model_crc = model_file_crc(data);
                self.models_replaced();
            }
            UploadKind::Config => {
                let c = NodeConfig::decode(data).map_err(|_| NackCode::BadContent)?;
                self.on_config(&c)?;
            }
        }
        Ok(())
    }

    /// A model upload's commit, streamed from the upload buffer into the
    /// candidates ([`Controller::load_models_from_bytes`]): no decoded file
    /// passes through the stack.
    fn load_model_upload(
        controller: &mut Controller<T, M, W, H, Z, C, P, L>,
        data: &[u8],
    ) -> Result<(), NackCode> {
        if M != 1 && M != 2 {
            return Err(NackCode::Unsupported);
        }
        // Checked first so that a file of another format version is told
        // apart from a damaged one; then streamed into the candidates.
        ModelFile::<T>::check(data).map_err(|e| match e {
            ModelFileError::UnsupportedVersion(_) => NackCode::Version,
            _ => NackCode::BadContent,
        })?;
        controller
            .load_models_from_bytes(data)
            .map_err(|_| NackCode::BadContent)
    }

    /// The body of [`Node::apply_models`].
    fn put_models(
        controller: &mut Controller<T, M, W, H, Z, C, P, L>,
        file: &ModelFile<T>,
    ) -> Result<(), NackCode> {
        if M != 1 && M != 2 {
            return Err(NackCode::Unsupported);
        }
        controller
            .load_models(file)
            .map_err(|_| NackCode::BadContent)
    }

    /// Puts a model file's models and command limits into the controller
    /// (see [`ModelFile::candidates`] for which candidates `M` gets), all
    /// or nothing. This is what a model upload does once the file is
    /// complete and checked.
    pub fn apply_models(&mut self, file: &ModelFile<T>) -> Result<(), NackCode> {
        Self::put_models(&mut self.controller, file)?;
        self.models_replaced();
        Ok(())
    }

    /// After new models: their command limits are the ones a
    /// configuration may narrow, and the defaults' limits.
    fn models_replaced(&mut self) {
        let [v, w] = self.controller.config().command_limits;
        self.trained_limits = [v, w];
        self.boot_config.speed_limits = limits_f32(&v);
        self.boot_config.turn_rate_limits = limits_f32(&w);
    }
}

/// Command limits in `f32` for the wire, rounded toward zero: limits that
/// hold zero come back within themselves, so that a host may send what it
/// read back.
pub(super) fn limits_f32<T: Scalar>(l: &Interval<T>) -> [f32; 2] {
    [toward_zero(l.lo.to_f64()), toward_zero(l.hi.to_f64())]
}

/// `x` in `f32`, rounded toward zero.
fn toward_zero(x: f64) -> f32 {
    let y = x as f32;
    if y != 0.0 && y.is_finite() && f64::from(y).abs() > x.abs() {
        // One unit in the last place less in magnitude, whatever the sign.
        f32::from_bits(y.to_bits() - 1)
    } else {
        y
    }
}
