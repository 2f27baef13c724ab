//! Reassembly of chunked uploads: chunks arrive in order, the whole is
//! checked against the announced length and CRC, and only then handed out.
//! Nothing of a partial or corrupt upload is ever applied.

use super::message::{NackCode, UploadBegin, UploadChunk, UploadKind};
use super::serial::crc32;

/// An upload of up to `N` bytes being received.
#[derive(Debug, Clone)]
pub struct Upload<const N: usize> {
    buf: [u8; N],
    received: usize,
    /// The begin of the upload in progress, if `active`. (Not an `Option`:
    /// its `None` would be a nonzero niche of `UploadKind`, and a node in a
    /// `static` must be all zero bits to stay in `.bss`.)
    expected: UploadBegin,
    active: bool,
}

impl<const N: usize> Default for Upload<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Upload<N> {
    /// Nothing in progress.
    pub const fn new() -> Self {
        Upload {
            buf: [0; N],
            received: 0,
            expected: UploadBegin {
                kind: UploadKind::Path,
                length: 0,
                crc: 0,
            },
            active: false,
        }
    }

    /// Starts an upload, dropping any in progress.
    pub fn begin(&mut self, begin: &UploadBegin) -> Result<(), NackCode> {
        self.active = false;
        self.received = 0;
        if usize::try_from(begin.length).map_or(true, |l| l > N) {
            return Err(NackCode::TooLarge);
        }
        self.expected = *begin;
        self.active = true;
        Ok(())
    }

    /// Appends a chunk; it must start where the last one ended (a repeated
    /// chunk, as a retrying host sends it, is accepted and ignored).
    pub fn chunk(&mut self, chunk: &UploadChunk<'_>) -> Result<(), NackCode> {
        let begin = self.in_progress_begin().ok_or(NackCode::NoUpload)?;
        let offset = usize::try_from(chunk.offset).map_err(|_| NackCode::BadOffset)?;
        let end = offset
            .checked_add(chunk.data.len())
            .ok_or(NackCode::BadOffset)?;
        let total = usize::try_from(begin.length).map_err(|_| NackCode::BadOffset)?;
        if end > total {
            return Err(NackCode::BadOffset);
        }
        if end <= self.received && self.buf.get(offset..end) == Some(chunk.data) {
            return Ok(());
        }
        if offset != self.received {
            return Err(NackCode::BadOffset);
        }
        self.buf
            .get_mut(offset..end)
            .ok_or(NackCode::TooLarge)?
            .copy_from_slice(chunk.data);
        self.received = end;
        Ok(())
    }

    /// Ends the upload: its bytes if it is complete and its CRC matches.
    /// Either way nothing remains in progress.
    pub fn commit(&mut self, kind: UploadKind) -> Result<&[u8], NackCode> {
        let begin = self.in_progress_begin().ok_or(NackCode::NoUpload)?;
        self.active = false;
        let received = core::mem::take(&mut self.received);
        if begin.kind != kind {
            return Err(NackCode::NoUpload);
        }
        let data = self.buf.get(..received).ok_or(NackCode::BadChecksum)?;
        if usize::try_from(begin.length).ok() != Some(received) || crc32(data) != begin.crc {
            return Err(NackCode::BadChecksum);
        }
        Ok(data)
    }

    /// Drops the upload in progress, if any.
    pub fn abort(&mut self) {
        self.active = false;
        self.received = 0;
    }

    /// Whether an upload is in progress.
    pub fn in_progress(&self) -> bool {
        self.active
    }

    fn in_progress_begin(&self) -> Option<UploadBegin> {
        self.active.then_some(self.expected)
    }
}
