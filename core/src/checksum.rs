//! The CRC shared by the serial frames, the uploads and the model file:
//! CRC-32/ISO-HDLC (zlib's `crc32`).

use crc::{Crc, CRC_32_ISO_HDLC};

/// CRC-32/ISO-HDLC, for digests fed in pieces.
pub(crate) const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// The CRC-32/ISO-HDLC of `bytes` (zlib's `crc32`), as frames and uploads
/// carry it.
pub fn crc32(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}
