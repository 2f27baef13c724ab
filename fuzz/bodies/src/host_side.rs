//! The host's side of the node bodies: sequence numbers, the simulated
//! robot the node drives, uploads (damaged or not, plainly or
//! authenticated) and the replies each request must get.

use arbitrary::Arbitrary;
use infeat::protocol::auth::KEY_LEN;
use infeat::protocol::can::{self, CanFrame};
use infeat::protocol::can_transfer::encode_transfer;
use infeat::protocol::message::{
    id, AuthenticatedCommit, HostMessage, StateEstimate, UploadBegin, UploadChunk, UploadCommit,
    UploadKind,
};
use infeat::protocol::serial::{crc32, encode_frame};
use infeat::protocol::{MAX_CHUNK, MAX_ENCODED, MAX_PAYLOAD};

use crate::harness::Harness;

/// The frame of `msg` as the host sends it.
pub(crate) fn host_frame(msg: &HostMessage<'_>, seq: u16) -> Vec<u8> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = msg.encode(&mut payload).expect("a host message encodes");
    let mut frame = [0u8; MAX_ENCODED];
    let len = encode_frame(msg.id(), seq, &payload[..n], &mut frame).expect("frames");
    frame[..len].to_vec()
}

/// How an upload is damaged.
#[derive(Debug, Clone, Copy, Arbitrary)]
pub(crate) enum Damage {
    None,
    FlipByte(u16),
    WrongCrc,
    Truncate(u16),
    SkipChunk(u8),
    RepeatChunk(u8),
    WrongKind,
    NoCommit,
}

/// How an upload is committed.
#[derive(Debug, Clone, Copy, Arbitrary)]
pub(crate) enum AuthOp {
    /// A plain commit.
    Plain,
    /// Authenticated with the node's key and the next counter.
    Right,
    /// Authenticated with a counter further ahead.
    Jump(u16),
    /// Authenticated with another key.
    WrongKey,
    /// Authenticated with a counter not above the last accepted one.
    Replay(u8),
}

/// How a state estimate relates to the simulated robot.
#[derive(Debug, Clone, Copy, Arbitrary)]
pub(crate) enum StateKind {
    /// The robot's state with small noise (in mm and mrad).
    Sim([i8; 5]),
    /// The last estimate again, exactly (a frozen sensor).
    Repeat,
    /// The robot's state with one value not finite.
    NotFinite(u8),
    /// Any values.
    Raw([f32; 5]),
}

/// The host: its sequence numbers, the simulated robot and the requests
/// awaiting an answer.
#[derive(Debug, Default)]
pub(crate) struct HostSide {
    seq: u16,
    transfer: u8,
    /// The node's upload key, as the host knows it.
    pub(crate) key: Option<[u8; KEY_LEN]>,
    /// Mode requests sent over CAN: the node answers them with this count
    /// as the sequence number.
    can_modes: u16,
    /// The robot `[x, y, θ, v, ω]`.
    robot: [f32; 5],
    last_state: Option<StateEstimate>,
    stamp_us: u64,
    /// Replies expected, in order: (id, seq) of requests sent.
    expected: Vec<(u8, u16)>,
    /// Whether an unmatched answer may come (raw bytes were sent).
    pub(crate) raw: bool,
    /// State estimates sent (each newer than the last).
    pub(crate) states: u32,
    /// Raw bytes were sent since the last frame: the next frame starts
    /// with a delimiter, as a host flushes a peer's decoder.
    pub(crate) flush: bool,
}

impl HostSide {
    fn next_seq(&mut self) -> u16 {
        self.seq = self.seq.wrapping_add(1);
        self.seq
    }

    pub(crate) fn send_serial(&mut self, h: &mut Harness, msg: &HostMessage<'_>) -> u16 {
        let seq = self.next_seq();
        let frame = host_frame(msg, seq);
        if !matches!(msg, HostMessage::State(_) | HostMessage::Heartbeat(_)) {
            self.expected.push((msg.id(), seq));
        }
        if core::mem::take(&mut self.flush) {
            h.serial(&[0]);
        }
        h.serial(&frame);
        seq
    }

    fn send_can(&mut self, h: &mut Harness, msg: &HostMessage<'_>) {
        match msg {
            HostMessage::State(s) => {
                let seq = self.next_seq();
                for f in can::encode_state(s, seq) {
                    h.can(&f);
                }
            }
            HostMessage::Mode(m) => {
                self.expected.push((id::MODE, self.can_modes));
                self.can_modes = self.can_modes.wrapping_add(1);
                h.can(&can::encode_mode(*m));
            }
            HostMessage::Heartbeat(hb) => {
                h.can(&can::HOST_HEARTBEAT.encode(&[f64::from(hb.uptime_ms)]))
            }
            _ => {
                self.transfer = self.transfer.wrapping_add(1);
                let t = self.transfer;
                self.expected.push((msg.id(), u16::from(t)));
                let mut frames = Vec::new();
                encode_transfer(msg, t, &mut |f: &CanFrame| frames.push(*f)).expect("encodes");
                for f in &frames {
                    h.can(f);
                }
            }
        }
    }

    pub(crate) fn send(&mut self, h: &mut Harness, can: bool, msg: &HostMessage<'_>) {
        if can {
            self.send_can(h, msg);
        } else {
            self.send_serial(h, msg);
        }
    }

    pub(crate) fn send_state_serial(&mut self, h: &mut Harness, kind: Option<StateKind>) {
        let s = self.state(kind.unwrap_or(StateKind::Sim([0; 5])), false);
        self.send_serial(h, &HostMessage::State(s));
    }

    /// The robot follows the last command over `dt` (a first-order drive
    /// and a unicycle).
    pub(crate) fn drive(&mut self, command: Option<[f32; 2]>, dt: f32) {
        let [x, y, th, v, w] = &mut self.robot;
        if let Some([vc, wc]) = command {
            let a = (dt / 0.2).min(1.0);
            *v += a * (vc - *v);
            *w += a * (wc - *w);
        }
        *x += *v * th.cos() * dt;
        *y += *v * th.sin() * dt;
        *th += *w * dt;
    }

    pub(crate) fn state(&mut self, kind: StateKind, std: bool) -> StateEstimate {
        self.stamp_us = self.stamp_us.wrapping_add(100_000);
        let r = self.robot;
        let values = match kind {
            StateKind::Sim(noise) => {
                let mut v = r;
                for (x, n) in v.iter_mut().zip(noise) {
                    *x += f32::from(n) * 1e-3;
                }
                v
            }
            StateKind::Repeat => match self.last_state {
                Some(s) => return s,
                None => r,
            },
            StateKind::NotFinite(which) => {
                let mut v = r;
                v[usize::from(which % 5)] = if which & 0x80 != 0 {
                    f32::INFINITY
                } else {
                    f32::NAN
                };
                v
            }
            StateKind::Raw(v) => v,
        };
        let s = StateEstimate {
            stamp_us: self.stamp_us,
            pose: [values[0], values[1], values[2]],
            twist: [values[3], values[4]],
            std: std.then_some([0.01, 0.01, 0.005, 0.02, 0.02]),
        };
        self.last_state = Some(s);
        s
    }

    /// An upload of `bytes` as `kind`, damaged as asked, committed plainly
    /// or with an authenticated commit as `auth` says.
    ///
    /// Checks: the node acks a commit only when it is authenticated
    /// exactly as the node's key asks (plain without a key; with a key,
    /// the right tag and a counter above the last accepted one, which the
    /// node then holds); a commit not so authenticated leaves the replay
    /// counter as it was.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn upload(
        &mut self,
        h: &mut Harness,
        can: bool,
        kind: UploadKind,
        bytes: &[u8],
        d: Damage,
        auth: AuthOp,
    ) {
        let mut content = bytes.to_vec();
        let mut crc = crc32(&content);
        match d {
            Damage::FlipByte(i) if !content.is_empty() => {
                let i = usize::from(i) % content.len();
                content[i] ^= 0x40;
            }
            Damage::WrongCrc => crc ^= 1,
            Damage::Truncate(n) => {
                let keep = content.len().saturating_sub(usize::from(n) + 1);
                content.truncate(keep);
            }
            _ => {}
        }
        let begin = UploadBegin {
            kind,
            length: bytes.len() as u32,
            crc,
        };
        self.send(h, can, &HostMessage::UploadBegin(begin));
        for (i, chunk) in content.chunks(MAX_CHUNK).enumerate() {
            if matches!(d, Damage::SkipChunk(k) if usize::from(k) == i) {
                continue;
            }
            let msg = HostMessage::UploadChunk(UploadChunk {
                offset: (i * MAX_CHUNK) as u32,
                data: chunk,
            });
            self.send(h, can, &msg);
            if matches!(d, Damage::RepeatChunk(k) if usize::from(k) == i) {
                self.send(h, can, &msg);
            }
        }
        let commit_kind = match (d, kind) {
            (Damage::NoCommit, _) => return,
            (Damage::WrongKind, UploadKind::Path) => UploadKind::Model,
            (Damage::WrongKind, _) => UploadKind::Path,
            (_, k) => k,
        };
        let last = h.node.upload_counter();
        let keyed = h.node.upload_key_set();
        let key = self.key.unwrap_or([0x11; KEY_LEN]);
        let (commit, legit) = match auth {
            AuthOp::Plain => (
                HostMessage::UploadCommit(UploadCommit { kind: commit_kind }),
                !keyed,
            ),
            AuthOp::Right | AuthOp::Jump(_) | AuthOp::WrongKey | AuthOp::Replay(_) => {
                let (counter, fresh) = match auth {
                    AuthOp::Right => (last.wrapping_add(1), last < u32::MAX),
                    AuthOp::Jump(k) => {
                        let c = last.saturating_add(u32::from(k) + 1);
                        (c, c > last)
                    }
                    AuthOp::Replay(k) => (last.saturating_sub(u32::from(k)), false),
                    _ => (last.wrapping_add(1), last < u32::MAX),
                };
                let mut key = key;
                if matches!(auth, AuthOp::WrongKey) {
                    key[0] ^= 1;
                }
                let tag =
                    infeat::protocol::auth::tag(&key, commit_kind, counter, bytes).expect("a tag");
                let msg = HostMessage::AuthenticatedCommit(AuthenticatedCommit {
                    kind: commit_kind,
                    counter,
                    tag,
                });
                (msg, keyed && fresh && !matches!(auth, AuthOp::WrongKey))
            }
        };
        let replies = h.seen.replies.len();
        self.send(h, can, &commit);
        let reply = h.seen.replies.get(replies).copied();
        match reply {
            Some((_, _, None)) => {
                assert!(legit, "the node applied a commit not authenticated as its key asks: {auth:?}, keyed {keyed}");
                if let HostMessage::AuthenticatedCommit(c) = commit {
                    assert_eq!(
                        h.node.upload_counter(),
                        c.counter,
                        "the accepted counter is held"
                    );
                }
            }
            Some((_, _, Some(_))) => {
                // An authentic commit uses up its counter even when its
                // content is refused; anything else leaves it.
                let now = h.node.upload_counter();
                let used = match commit {
                    HostMessage::AuthenticatedCommit(c) => legit && now == c.counter,
                    _ => false,
                };
                assert!(
                    now == last || used,
                    "a refused commit moved the counter {last} -> {now} ({auth:?})"
                );
            }
            None => panic!("no reply to a commit"),
        }
    }

    /// Every reply the node sent so far answers the requests in order.
    pub(crate) fn check_replies(&mut self, h: &Harness) {
        if self.raw {
            return;
        }
        let got: Vec<(u8, u16)> = h.seen.replies.iter().map(|r| (r.0, r.1)).collect();
        assert_eq!(got, self.expected, "one reply per request, in order");
    }
}
