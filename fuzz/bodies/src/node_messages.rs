//! The `node_messages` target: the node on valid host messages built with
//! `arbitrary`, over serial and CAN.

use arbitrary::{Arbitrary, Unstructured};
use infeat::model_file::{file_len, ScalarKind};
use infeat::protocol::auth::KEY_LEN;
use infeat::protocol::can::CanFrame;
use infeat::protocol::encode_path;
use infeat::protocol::message::{id, HostHeartbeat, HostMessage, Mode, UploadKind, Variant};
use infeat::protocol::MAX_PAYLOAD;
use infeat_sim::wire::hil::FIRMWARE_MODELS;

use crate::harness::{config_applied, preset_config, Harness};
use crate::host_side::{AuthOp, Damage, HostSide, StateKind};
use crate::model_file::firmware_models;

/// A float field of a configuration: the preset's, scaled, or any.
#[derive(Debug, Clone, Copy, Arbitrary)]
enum FloatOp {
    Keep,
    Scale(i8),
    Raw(f32),
}

impl FloatOp {
    fn apply(self, x: f32) -> f32 {
        match self {
            FloatOp::Keep => x,
            FloatOp::Scale(k) => x * (f32::from(k) / 32.0),
            FloatOp::Raw(v) => v,
        }
    }
}

/// One thing the host does.
#[derive(Debug, Arbitrary)]
enum NodeOp {
    /// A state estimate, `dt_ms` after the last event.
    State {
        can: bool,
        kind: StateKind,
        std: bool,
        dt_ms: u8,
    },
    Mode {
        can: bool,
        mode: u8,
    },
    Config {
        can: bool,
        speed: [FloatOp; 2],
        turn: [FloatOp; 2],
        step: [FloatOp; 2],
        stop: [FloatOp; 2],
        weights: [FloatOp; 10],
        stale_after: u8,
        watchdog: u8,
        variant: u8,
    },
    /// A path through waypoints (in half metres).
    Path {
        can: bool,
        points: Vec<(i8, i8)>,
        damage: Damage,
        auth: AuthOp,
    },
    /// The firmware's model file with other command limits (in 1/16 of
    /// the firmware's), over serial.
    Model {
        limits: [i8; 4],
        damage: Damage,
        auth: AuthOp,
    },
    /// A configuration as an upload (the preset's, scaled).
    ConfigUpload {
        can: bool,
        step: [i8; 2],
        damage: Damage,
        auth: AuthOp,
    },
    /// Sets the node's upload key (or none) and its last counter.
    SetKey {
        key: Option<u8>,
        counter: u16,
    },
    Heartbeat {
        can: bool,
        ms: u32,
    },
    /// Time passes, with a poll.
    Advance {
        ms: u16,
    },
    /// Arbitrary bytes on the serial link.
    Raw(Vec<u8>),
    /// An arbitrary CAN frame.
    RawCan {
        id: u16,
        len: u8,
        data: [u8; 8],
    },
}

/// The node on a sequence of valid host messages (and some garbage) built
/// with `arbitrary`: state estimates of a simulated robot driven by the
/// node's own commands (noisy, repeated, not finite or anything), modes,
/// configurations (the preset's perturbed, or any values), path and model
/// uploads (damaged or not), heartbeats, time passing, on the serial link
/// or on CAN.
///
/// Checks: everything [`node_bytes`](crate::node_bytes) checks; and, while
/// no garbage was sent, one reply per request in order; an acked
/// configuration is the controller's afterwards and a nacked one changed
/// nothing.
pub fn node_messages(data: &[u8]) {
    node_messages_stats(data);
}

/// [`node_messages`], returning the node's stats.
pub fn node_messages_stats(data: &[u8]) -> infeat::node::NodeStats {
    let mut u = Unstructured::new(data);
    let mut h = Harness::new();
    let mut host = HostSide::default();
    let models = firmware_models();
    for _ in 0..48 {
        if u.is_empty() {
            break;
        }
        let Ok(op) = NodeOp::arbitrary(&mut u) else {
            break;
        };
        match op {
            NodeOp::State {
                can,
                kind,
                std,
                dt_ms,
            } => {
                let dt = f32::from(dt_ms) * 1e-3;
                host.drive(h.seen.last_command, dt);
                h.advance(u64::from(dt_ms) * 1000);
                let s = host.state(kind, std && !can);
                host.states += 1;
                host.send(&mut h, can, &HostMessage::State(s));
            }
            NodeOp::Mode { can, mode } => {
                let m = match mode % 3 {
                    0 => Mode::Stop,
                    1 => Mode::Start,
                    _ => Mode::Hold,
                };
                host.send(&mut h, can, &HostMessage::Mode(m));
            }
            NodeOp::Config {
                can,
                speed,
                turn,
                step,
                stop,
                weights,
                stale_after,
                watchdog,
                variant,
            } => {
                let base = preset_config(&h.node);
                let ap = |ops: &[FloatOp], xs: &[f32], out: &mut [f32]| {
                    for ((o, x), op) in out.iter_mut().zip(xs).zip(ops) {
                        *o = op.apply(*x);
                    }
                };
                let mut c = base;
                ap(&speed, &base.speed_limits, &mut c.speed_limits);
                ap(&turn, &base.turn_rate_limits, &mut c.turn_rate_limits);
                ap(&step, &base.command_step, &mut c.command_step);
                ap(&stop, &base.stop_rate, &mut c.stop_rate);
                ap(&weights, &base.weights, &mut c.weights);
                c.stale_after = stale_after % 8;
                c.watchdog_samples = watchdog % 8;
                c.variant = match variant % 3 {
                    0 => Variant::AsBuilt,
                    1 => Variant::Fixed,
                    _ => Variant::Adaptive,
                };
                let before = *h.node.controller().config();
                let replies = h.seen.replies.len();
                host.send(&mut h, can, &HostMessage::Config(c));
                let reply = h.seen.replies.get(replies).copied();
                match reply {
                    Some((_, _, None)) => {
                        assert!(config_applied(&h.node, &c), "an acked config is applied")
                    }
                    Some((_, _, Some(_))) => assert!(
                        format!("{:?}", h.node.controller().config()) == format!("{before:?}"),
                        "a nacked config changes nothing"
                    ),
                    None => panic!("no reply to a configuration"),
                }
            }
            NodeOp::Path {
                can,
                points,
                damage,
                auth,
            } => {
                let pts: Vec<[f32; 2]> = points
                    .iter()
                    .take(300)
                    .map(|&(x, y)| [f32::from(x) * 0.5, f32::from(y) * 0.5])
                    .collect();
                let mut bytes = vec![0u8; infeat::protocol::path_upload_len(pts.len())];
                let n = encode_path(&pts, &mut bytes).expect("paths encode");
                // Over CAN a transfer carries one chunk: keep it short.
                let bytes = &bytes[..n];
                host.upload(&mut h, can, UploadKind::Path, bytes, damage, auth);
            }
            NodeOp::Model {
                limits,
                damage,
                auth,
            } => {
                let mut file = models.clone();
                let l = file.command_limits();
                let scale = |x: f32, k: i8| x * (1.0 + f32::from(k) / 16.0);
                file.channels[0].limits.lo = scale(l[0].lo, limits[0]);
                file.channels[0].limits.hi = scale(l[0].hi, limits[1]);
                file.channels[1].limits.lo = scale(l[1].lo, limits[2]);
                file.channels[1].limits.hi = scale(l[1].hi, limits[3]);
                let mut bytes = vec![0u8; file_len(ScalarKind::F32)];
                let bytes = match file.encode(&mut bytes) {
                    Ok(n) => bytes[..n].to_vec(),
                    // Limits out of order: the original file, damaged.
                    Err(_) => FIRMWARE_MODELS.to_vec(),
                };
                host.upload(&mut h, false, UploadKind::Model, &bytes, damage, auth);
            }
            NodeOp::ConfigUpload {
                can,
                step,
                damage,
                auth,
            } => {
                let mut c = preset_config(&h.node);
                for (s, k) in c.command_step.iter_mut().zip(step) {
                    *s *= 1.0 + f32::from(k) / 64.0;
                }
                let mut bytes = [0u8; MAX_PAYLOAD];
                let n = c.encode(&mut bytes).expect("a configuration encodes");
                let before = *h.node.controller().config();
                let replies = h.seen.replies.len();
                host.upload(&mut h, can, UploadKind::Config, &bytes[..n], damage, auth);
                let acked = h.seen.replies[replies..].last().is_some_and(|r| {
                    r.0 != id::UPLOAD_BEGIN && r.0 != id::UPLOAD_CHUNK && r.2.is_none()
                });
                if acked {
                    assert!(
                        config_applied(&h.node, &c),
                        "an acked configuration upload is applied"
                    );
                } else {
                    assert!(
                        format!("{:?}", h.node.controller().config()) == format!("{before:?}"),
                        "a refused configuration upload changes nothing"
                    );
                }
            }
            NodeOp::SetKey { key, counter } => {
                host.key = key.map(|k| [k; KEY_LEN]);
                h.node.set_upload_key(host.key, u32::from(counter));
            }
            NodeOp::Heartbeat { can, ms } => {
                host.send(
                    &mut h,
                    can,
                    &HostMessage::Heartbeat(HostHeartbeat { uptime_ms: ms }),
                );
            }
            NodeOp::Advance { ms } => h.advance(u64::from(ms) * 1000),
            NodeOp::Raw(bytes) => {
                host.raw = true;
                host.flush = true;
                h.serial(&bytes);
            }
            NodeOp::RawCan { id, len, data } => {
                host.raw = true;
                let len = len % 9;
                let mut d = [0u8; 8];
                d[..usize::from(len)].copy_from_slice(&data[..usize::from(len)]);
                h.can(&CanFrame {
                    id: id & 0x7FF,
                    len,
                    data: d,
                });
            }
        }
        host.check_replies(&h);
    }
    h.advance(1_000_000);
    h.check_stats();
    host.check_replies(&h);
    if !host.raw {
        // Every estimate is newer than the last: each is answered.
        assert_eq!(h.state_commands(), host.states, "one command per state");
    }
    *h.node.stats()
}
