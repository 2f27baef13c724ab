//! Offline training of the learned input-feature pairs (paper Sec. III-A1,
//! III-A2 and IV-A) and their accuracy figures (Sec. IV-B).
//!
//! Per channel (speed, turn rate):
//!
//! 1. **Forward model** `f`: inputs `(v, ω, u)`, target the measured rate
//!    `ξ'` (finite differences, [`crate::world::dataset`]); L1 loss; a random 20 %
//!    of the samples held out for validation; the parameters of the epoch
//!    with the lowest validation loss are kept.
//! 2. **Inverse model** `f⁻¹`: trained on the noise-free data set `D^f` that
//!    `f` generates on the same samples, inputs `(v, ω, ξ'^f = f(v, ω, u))`,
//!    target `u`, same split and loss.
//!
//! Both are the paper's network, 3 inputs → 3 × 20 ReLU → 1 output.
//!
//! The forward model carries one addition to the paper's recipe, a
//! **monotonicity penalty**: per training sample, `max(0, m − ∂f/∂u)` at the
//! sample's state and a random command from the training range (weight and
//! margin `m` in [`TrainConfig`]). The paper assumes `f` invertible in `u`,
//! and the core's inversion ([`infeat::input_feature`]) brackets the command
//! between the limits, which is exact only for a monotone `f`; without the
//! penalty an L1 fit wobbles where the actuator saturates and `f` is nearly
//! flat, and some logged features cannot be inverted (see
//! docs/DECISIONS.md). The standardisation (means and standard deviations
//! of the training split's inputs and target) is part of the model, so the
//! exported [`FeatureMlp`](infeat::mlp::FeatureMlp) takes raw SI values;
//! its parameters are written in exactly the core's order (PyTorch
//! `nn.Linear` order, see [`infeat::mlp`]).
//!
//! The trainer is a direct `f64` forward/backward pass over fixed-size
//! layers with Adam, in the very parameter layout the core uses, so the
//! exported model reproduces the trainer's predictions to rounding
//! (≤ 1e-12). Its gradients are checked against finite differences (in
//! [`network`]'s tests) and the whole trainer against candle in
//! `tests/tests/end_to_end/trainer_reference.rs`; why it is hand-written is in
//! docs/DECISIONS.md.
//!
//! # Layout
//!
//! [`config`] holds the settings, errors and progress reports; [`network`]
//! the network and its gradients; [`fit`] the loop that trains one network;
//! [`pairs`] a channel's forward model, `D^f` and inverse model, and both
//! channels; [`accuracy`] the Sec. IV-B figures; [`blr`] the initial online
//! models' regression samples. Their public items are re-exported here.
//!
//! # Accuracy (Sec. IV-B)
//!
//! [`ChannelAccuracy`] holds the 50th/75th/95th percentiles of
//! `|f(v, ω, u) − ξ'|` (forward, against the measured rate),
//! `|f⁻¹(v, ω, ξ'^f) − u|` (inverse, against the true command; the raw
//! network, without the core's Newton refinement) and
//! `|f(v, ω, f⁻¹(v, ω, ξ'^f)) − ξ'^f|` (round trip), computed with the
//! exported core networks, the ones the robot runs.
//!
//! # Initial online models
//!
//! The online model's initial values are the batch Bayesian linear
//! regression of `ξ'` on `φ = [ξ'^f, ξ]` over the training data (eq. 10 and
//! 19): [`TrainedChannel::blr_samples`] gives those `(φ, ξ')` pairs for the
//! learned pair and for the identity pair (`φ = [u, ξ]`, the "BLR"
//! baseline), and [`TrainedChannel::initial_blr`] feeds them to
//! [`RecursiveBlr::from_batch`](infeat::blr::RecursiveBlr::from_batch).
//!
//! # Example
//!
//! ```
//! use infeat::Channel;
//! use infeat_sim::learning::training::{train, TrainConfig};
//! use infeat_sim::world::dataset::{generate, GenerateConfig};
//! use infeat_sim::world::plant::Terrain;
//!
//! let log = generate(&Terrain::training(), &GenerateConfig { samples: 400, ..Default::default() })?;
//! let config = TrainConfig { epochs: 3, inverse_epochs: 3, ..TrainConfig::default() };
//! let models = train(&log, &config, &|_report| {})?;
//!
//! let accuracy = models.accuracy();
//! assert!(accuracy.speed.forward.p50 > 0.0);
//! let pair = models.channel(Channel::Speed).learned_feature();
//! # let _ = pair;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod accuracy;
pub mod blr;
pub mod config;
pub mod fit;
pub mod network;
pub mod pairs;

pub use accuracy::{evaluate_pair, ChannelAccuracy, ModelAccuracy, Percentiles};
pub use blr::{identity_blr_samples, PairKind};
pub use config::{EpochReport, NetworkRole, Progress, TrainConfig, TrainError};
pub use fit::{train_network, EpochLosses, TrainedNetwork};
pub use network::{Network, PARAMS};
pub use pairs::{train, train_channel, TrainedChannel, TrainedModels, MIN_SAMPLES};
