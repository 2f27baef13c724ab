//! The negative acknowledgement codes: why the node refused a request,
//! one byte on the wire (the table of `docs/PROTOCOL.md`).

use super::wire::WireError;

/// Negative acknowledgement codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NackCode {
    /// The payload does not parse.
    BadPayload,
    /// The id is unknown.
    UnknownId,
    /// An upload chunk or commit without a matching begin.
    NoUpload,
    /// An upload chunk outside the announced length or out of order.
    BadOffset,
    /// The upload is shorter than announced, or its CRC does not match.
    BadChecksum,
    /// The upload's content is invalid (e.g. a path too short or too long).
    BadContent,
    /// The configuration is out of range.
    BadConfig,
    /// This node does not accept the request (e.g. model uploads).
    Unsupported,
    /// The upload is larger than the node can hold.
    TooLarge,
    /// The node has an upload key and the request is not authenticated by
    /// it: no tag (a plain commit or configuration), or a tag that does
    /// not match.
    Unauthenticated,
    /// The tag matches but the counter is not above the last accepted one.
    Replayed,
    /// Another version: a frame of another protocol version, or a model
    /// file of another format version.
    Version,
    /// A start before any path was uploaded.
    NoPath,
}

impl NackCode {
    /// The byte on the wire.
    pub fn code(self) -> u8 {
        match self {
            NackCode::BadPayload => 1,
            NackCode::UnknownId => 2,
            NackCode::NoUpload => 3,
            NackCode::BadOffset => 4,
            NackCode::BadChecksum => 5,
            NackCode::BadContent => 6,
            NackCode::BadConfig => 7,
            NackCode::Unsupported => 8,
            NackCode::TooLarge => 9,
            NackCode::Unauthenticated => 10,
            NackCode::Replayed => 11,
            NackCode::Version => 12,
            NackCode::NoPath => 13,
        }
    }

    /// The code of a byte on the wire.
    pub fn from_code(c: u8) -> Result<Self, WireError> {
        Ok(match c {
            1 => NackCode::BadPayload,
            2 => NackCode::UnknownId,
            3 => NackCode::NoUpload,
            4 => NackCode::BadOffset,
            5 => NackCode::BadChecksum,
            6 => NackCode::BadContent,
            7 => NackCode::BadConfig,
            8 => NackCode::Unsupported,
            9 => NackCode::TooLarge,
            10 => NackCode::Unauthenticated,
            11 => NackCode::Replayed,
            12 => NackCode::Version,
            13 => NackCode::NoPath,
            _ => return Err(WireError::BadValue("code")),
        })
    }
}
