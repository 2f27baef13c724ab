//! The host's end of the serial protocol: frames host messages with a
//! running sequence number and decodes what the node sends back. Used by
//! the TCP node server's tests, the hardware-in-the-loop driver and the
//! end-to-end tests.

use infeat::protocol::message::{
    HostMessage, NodeMessage, UploadBegin, UploadChunk, UploadCommit, UploadKind,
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

/// The host side of one link.
#[derive(Debug, Default)]
pub struct HostLink {
    seq: u16,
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
        let mut frames = vec![self.frame(&HostMessage::UploadBegin(UploadBegin {
            kind,
            length: u32::try_from(data.len()).unwrap_or(u32::MAX),
            crc: crc32(data),
        }))];
        for (i, chunk) in data.chunks(MAX_CHUNK).enumerate() {
            frames.push(self.frame(&HostMessage::UploadChunk(UploadChunk {
                offset: u32::try_from(i * MAX_CHUNK).unwrap_or(u32::MAX),
                data: chunk,
            })));
        }
        frames.push(self.frame(&HostMessage::UploadCommit(UploadCommit { kind })));
        frames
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
