//! The host's end of the serial protocol: frames host messages with a
//! running sequence number (or, for the CAN link, as segmented transfers
//! with a running transfer id) and decodes what the node sends back. Used by
//! the TCP node server's tests, the hardware-in-the-loop driver and the
//! end-to-end tests. Uploads go plain or, to a node with an upload key,
//! authenticated ([`infeat::protocol::auth`]).

use infeat::protocol::auth::{self, KEY_LEN};
use infeat::protocol::can::CanFrame;
use infeat::protocol::can_transfer::{encode_transfer, Direction, TransferInput, TransferReceiver};
use infeat::protocol::message::{
    AuthenticatedCommit, ConfigWhich, HostMessage, Identity, NodeConfig, NodeMessage, UploadBegin,
    UploadChunk, UploadCommit, UploadKind,
};
use infeat::protocol::serial::{crc32, encode_frame, DecoderStats, FrameDecoder};
use infeat::protocol::{MAX_CHUNK, MAX_ENCODED, MAX_PAYLOAD};

/// A message from the node with the sequence number of its frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received {
    /// The node's sequence number.
    pub seq: u16,
    /// The message.
    pub msg: NodeMessage,
}

/// One host message as a segmented CAN transfer.
#[derive(Debug, Clone)]
pub struct CanTransfer {
    /// The serial message id it carries.
    pub message: u8,
    /// Its transfer id (the `seq` of the `NODE_ACK` answering it).
    pub transfer: u8,
    /// `TRANSFER_START` and the `TRANSFER_DATA` frames.
    pub frames: Vec<CanFrame>,
}

/// What a describe request (`0x50`) gets back: who the node is, the
/// configuration it runs and the one it booted with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Description {
    /// Versions, the model file, capacities.
    pub identity: Identity,
    /// The configuration in use.
    pub current: NodeConfig,
    /// The configuration the node booted with: its defaults.
    pub boot: NodeConfig,
}

impl Description {
    /// The description in the node's messages, once all of it is there
    /// (the last of each part counts).
    pub fn from_messages<'a>(msgs: impl IntoIterator<Item = &'a NodeMessage>) -> Option<Self> {
        let (mut identity, mut current, mut boot) = (None, None, None);
        for m in msgs {
            match m {
                NodeMessage::Identity(i) => identity = Some(*i),
                NodeMessage::Config(c) if c.which == ConfigWhich::Current => {
                    current = Some(c.config)
                }
                NodeMessage::Config(c) => boot = Some(c.config),
                _ => {}
            }
        }
        Some(Description {
            identity: identity?,
            current: current?,
            boot: boot?,
        })
    }
}

/// Asks the node at the other end of `stream` (the serial protocol, e.g.
/// `infeat-sim node`) to describe itself; waits up to `timeout` for all of
/// the answer.
pub fn describe_over(
    stream: &mut std::net::TcpStream,
    timeout: std::time::Duration,
) -> anyhow::Result<Description> {
    use std::io::{Read, Write};
    let mut link = HostLink::new();
    // A leading delimiter ends whatever the node's decoder holds.
    let mut request = vec![0u8];
    request.extend(link.frame(&HostMessage::Describe));
    stream.write_all(&request)?;
    let deadline = std::time::Instant::now() + timeout;
    let mut heard = Vec::new();
    let mut buf = [0u8; 4096];
    while std::time::Instant::now() < deadline {
        stream.set_read_timeout(Some(std::time::Duration::from_millis(100)))?;
        let n = match stream.read(&mut buf) {
            Ok(0) => anyhow::bail!("the node closed the link"),
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                0
            }
            Err(e) => return Err(e.into()),
        };
        heard.extend(link.receive(&buf[..n]).into_iter().map(|r| r.msg));
        if let Some(d) = Description::from_messages(&heard) {
            return Ok(d);
        }
    }
    anyhow::bail!("no description from the node within {timeout:?}")
}

/// The node's messages that come over CAN as segmented transfers from the
/// node (`NODE_TRANSFER_START`, `NODE_TRANSFER_DATA`: its description).
#[derive(Debug, Clone)]
pub struct NodeTransfers(TransferReceiver);

impl Default for NodeTransfers {
    fn default() -> Self {
        NodeTransfers(TransferReceiver::of(Direction::NodeToHost))
    }
}

impl NodeTransfers {
    /// The node message a frame completes, if it completes one that
    /// parses.
    pub fn push(&mut self, frame: &CanFrame) -> Option<NodeMessage> {
        match self.0.push(frame) {
            TransferInput::Complete { message, .. } => {
                NodeMessage::decode(message, self.0.payload())
                    .ok()
                    .flatten()
            }
            _ => None,
        }
    }
}

/// The messages of a whole upload: begin, chunks, commit (authenticated
/// with `(key, counter)` if given).
pub(crate) fn upload_messages<'a>(
    kind: UploadKind,
    data: &'a [u8],
    auth: Option<(&[u8; KEY_LEN], u32)>,
) -> Vec<HostMessage<'a>> {
    let mut msgs = vec![HostMessage::UploadBegin(UploadBegin {
        kind,
        length: u32::try_from(data.len()).unwrap_or(u32::MAX),
        crc: crc32(data),
    })];
    for (i, chunk) in data.chunks(MAX_CHUNK).enumerate() {
        msgs.push(HostMessage::UploadChunk(UploadChunk {
            offset: u32::try_from(i * MAX_CHUNK).unwrap_or(u32::MAX),
            data: chunk,
        }));
    }
    msgs.push(match auth {
        None => HostMessage::UploadCommit(UploadCommit { kind }),
        Some((key, counter)) => HostMessage::AuthenticatedCommit(AuthenticatedCommit {
            kind,
            counter,
            tag: auth::tag(key, kind, counter, data).expect("an upload's length fits a u32"),
        }),
    });
    msgs
}

/// The content of a [`UploadKind::Config`] upload: the configuration
/// message's payload.
pub fn config_content(config: &NodeConfig) -> Vec<u8> {
    let mut out = vec![0u8; NodeConfig::LEN];
    let n = config
        .encode(&mut out)
        .expect("NodeConfig::LEN bytes hold one");
    out.truncate(n);
    out
}

/// An upload key from its text form: 64 hexadecimal digits (32 bytes),
/// surrounding whitespace ignored, as in a key file.
pub fn parse_upload_key(text: &str) -> anyhow::Result<[u8; KEY_LEN]> {
    let hex = text.trim();
    anyhow::ensure!(
        hex.len() == 2 * KEY_LEN && hex.is_ascii(),
        "an upload key is {} hexadecimal digits, not {} characters",
        2 * KEY_LEN,
        hex.chars().count()
    );
    let mut key = [0u8; KEY_LEN];
    for (i, b) in key.iter_mut().enumerate() {
        let digits = &hex[2 * i..2 * i + 2];
        *b = u8::from_str_radix(digits, 16)
            .map_err(|_| anyhow::anyhow!("not hexadecimal: {digits:?}"))?;
    }
    Ok(key)
}

/// The host side of one link (the serial protocol, and the segmented
/// transfers of the CAN link).
#[derive(Debug, Default)]
pub struct HostLink {
    seq: u16,
    transfer: u8,
    decoder: FrameDecoder,
    /// Frames that decoded but held no node message (an unknown id or a
    /// payload that does not parse).
    pub unreadable: u32,
}

impl HostLink {
    /// A link whose first frame has sequence number 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// The sequence number the next frame gets.
    pub fn next_seq(&self) -> u16 {
        self.seq
    }

    /// The frame of `msg`, delimiter included.
    pub fn frame(&mut self, msg: &HostMessage<'_>) -> Vec<u8> {
        let mut payload = [0u8; MAX_PAYLOAD];
        let mut out = [0u8; MAX_ENCODED];
        // Host messages fit a payload by construction (chunks are cut to
        // MAX_CHUNK), and MAX_ENCODED holds any frame.
        let n = msg
            .encode(&mut payload)
            .expect("host messages fit a payload");
        let len = encode_frame(msg.id(), self.seq, &payload[..n], &mut out)
            .expect("a MAX_ENCODED buffer holds any frame");
        self.seq = self.seq.wrapping_add(1);
        out[..len].to_vec()
    }

    /// The frames of a whole upload: begin, chunks, commit.
    pub fn upload(&mut self, kind: UploadKind, data: &[u8]) -> Vec<Vec<u8>> {
        upload_messages(kind, data, None)
            .iter()
            .map(|m| self.frame(m))
            .collect()
    }

    /// The frames of a whole upload authenticated under `key` with
    /// `counter` (above the last one the node accepted): begin, chunks, and
    /// the authenticated commit.
    pub fn upload_authenticated(
        &mut self,
        kind: UploadKind,
        data: &[u8],
        key: &[u8; KEY_LEN],
        counter: u32,
    ) -> Vec<Vec<u8>> {
        upload_messages(kind, data, Some((key, counter)))
            .iter()
            .map(|m| self.frame(m))
            .collect()
    }

    /// The transfer id the next CAN transfer gets.
    pub fn next_transfer(&self) -> u8 {
        self.transfer
    }

    /// The CAN frames of `msg` as a segmented transfer with the next
    /// transfer id.
    pub fn transfer(&mut self, msg: &HostMessage<'_>) -> Vec<CanFrame> {
        let mut frames = Vec::new();
        encode_transfer(msg, self.transfer, &mut |f: &CanFrame| frames.push(*f))
            .expect("host messages fit a payload");
        self.transfer = self.transfer.wrapping_add(1);
        frames
    }

    /// A whole upload as CAN transfers (begin, chunks, commit), each with
    /// its message id and transfer id.
    pub fn can_upload(&mut self, kind: UploadKind, data: &[u8]) -> Vec<CanTransfer> {
        self.can_transfers(&upload_messages(kind, data, None))
    }

    /// [`HostLink::upload_authenticated`] as CAN transfers.
    pub fn can_upload_authenticated(
        &mut self,
        kind: UploadKind,
        data: &[u8],
        key: &[u8; KEY_LEN],
        counter: u32,
    ) -> Vec<CanTransfer> {
        self.can_transfers(&upload_messages(kind, data, Some((key, counter))))
    }

    fn can_transfers(&mut self, msgs: &[HostMessage<'_>]) -> Vec<CanTransfer> {
        msgs.iter()
            .map(|m| CanTransfer {
                message: m.id(),
                transfer: self.transfer,
                frames: self.transfer(m),
            })
            .collect()
    }

    /// Decodes bytes from the node.
    pub fn receive(&mut self, bytes: &[u8]) -> Vec<Received> {
        let mut out = Vec::new();
        for &b in bytes {
            if let Some(Ok(h)) = self.decoder.push(b) {
                match NodeMessage::decode(h.id, self.decoder.payload()) {
                    Ok(Some(msg)) => out.push(Received { seq: h.seq, msg }),
                    _ => self.unreadable += 1,
                }
            }
        }
        out
    }

    /// What the decoder rejected.
    pub fn decoder_stats(&self) -> &DecoderStats {
        self.decoder.stats()
    }
}
