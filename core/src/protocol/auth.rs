//! Authenticated uploads: the tag that proves an upload comes from the
//! holder of the node's pre-shared key, and its check against replay.
//!
//! The tag is HMAC-SHA256 (RFC 2104, FIPS 180-4) under a 32-byte key over
//!
//! ```text
//! DOMAIN ‖ kind ‖ counter ‖ length ‖ content
//! ```
//!
//! — [`DOMAIN`] (16 ASCII bytes naming the scheme and its version), the
//! kind's code (`u8`), the counter (`u32`, little-endian), the content's
//! length (`u32`, little-endian) and the whole upload. Every field that
//! decides what the node does is under the tag, each at a fixed offset, so a
//! tag made for one kind, counter or content never fits another; the
//! version in [`DOMAIN`] keeps a later scheme's tags from fitting this one.
//! The counter is what makes a recorded upload useless: the node accepts
//! only a counter above the last one it applied ([`Authenticator`]).
//! `docs/PROTOCOL.md` specifies the bytes and gives a test vector.
//!
//! Tags are compared in constant time (`hmac`'s `verify_slice`), so how
//! long a refusal takes tells nothing about how much of a forged tag was
//! right.
//!
//! # Panic contract
//!
//! Nothing here panics or allocates, on any key, counter, content or tag.

use core::fmt;

use hmac::{Hmac, Mac};
use sha2::Sha256;

use super::message::{NackCode, UploadKind};
use super::wire::WireError;

/// Bytes of a tag (a whole HMAC-SHA256, not truncated): the width of the
/// message field that carries it.
pub use super::message::TAG_LEN;

/// Bytes of an upload key.
pub const KEY_LEN: usize = 32;
/// The first bytes under every tag: the scheme and its version.
pub const DOMAIN: &[u8; 16] = b"infeat-upload-v1";

type HmacSha256 = Hmac<Sha256>;

/// The MAC state after `parts` under `key`. `None` only if `hmac` refused
/// the key, which it never does (HMAC defines keys of any length): an
/// `Option` rather than an `unwrap`, so that nothing here can panic.
fn mac(key: &[u8], parts: &[&[u8]]) -> Option<HmacSha256> {
    let mut m = HmacSha256::new_from_slice(key).ok()?;
    for p in parts {
        m.update(p);
    }
    Some(m)
}

/// HMAC-SHA256 under `key` (of any length) of the concatenation of
/// `parts`: the primitive under [`tag`], for known-answer tests (RFC 4231).
/// `None` never happens in practice (see above).
pub fn hmac_sha256(key: &[u8], parts: &[&[u8]]) -> Option<[u8; TAG_LEN]> {
    mac(key, parts).map(|m| m.finalize().into_bytes().into())
}

/// The MAC state after the tag's whole input; `None` for content longer
/// than a `u32` length says (no upload is: its begin announces a `u32`).
fn upload_mac(
    key: &[u8; KEY_LEN],
    kind: UploadKind,
    counter: u32,
    content: &[u8],
) -> Option<HmacSha256> {
    let length = u32::try_from(content.len()).ok()?;
    mac(
        key,
        &[
            DOMAIN,
            &[kind.code()],
            &counter.to_le_bytes(),
            &length.to_le_bytes(),
            content,
        ],
    )
}

/// The tag of an upload of `kind` with `counter` and `content`, under
/// `key`: what the host puts in its [`super::message::AuthenticatedCommit`].
pub fn tag(
    key: &[u8; KEY_LEN],
    kind: UploadKind,
    counter: u32,
    content: &[u8],
) -> Result<[u8; TAG_LEN], WireError> {
    let m = upload_mac(key, kind, counter, content).ok_or(WireError::BadValue("length"))?;
    Ok(m.finalize().into_bytes().into())
}

/// Whether `tag` is the tag of that upload under `key`, compared in
/// constant time.
pub fn verify(
    key: &[u8; KEY_LEN],
    kind: UploadKind,
    counter: u32,
    content: &[u8],
    tag: &[u8; TAG_LEN],
) -> bool {
    upload_mac(key, kind, counter, content).is_some_and(|m| m.verify_slice(tag).is_ok())
}

/// Why an upload's authentication failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AuthError {
    /// The node has a key and the upload came without a tag.
    Missing,
    /// The tag is not the upload's under the node's key (a tampered
    /// upload, a wrong key, or a tag made for another kind or counter).
    BadTag,
    /// The tag matches, but its counter is not above the last accepted.
    Replayed,
    /// A tag came, but the node has no key to check it with.
    NoKey,
}

impl AuthError {
    /// The nack code the node answers with: [`NackCode::Unauthenticated`]
    /// for a missing or wrong tag, [`NackCode::Replayed`], and
    /// [`NackCode::Unsupported`] for a tag at a node without a key.
    pub fn nack_code(self) -> NackCode {
        match self {
            AuthError::Missing | AuthError::BadTag => NackCode::Unauthenticated,
            AuthError::Replayed => NackCode::Replayed,
            AuthError::NoKey => NackCode::Unsupported,
        }
    }
}

/// The node's side: its key, if it has one, and the counter of the last
/// upload it accepted.
///
/// Without a key every upload without a tag passes (the protocol without
/// authentication). With one, only an upload whose tag matches and
/// whose counter is above [`Authenticator::last_counter`] passes, and
/// [`Authenticator::accept`] moves the counter once the upload is applied.
///
/// The key is a `[u8; 32]` and a flag rather than an `Option`: all zero
/// bits when there is none, so that a node in a `static` stays in `.bss`.
/// `Debug` does not show the key.
#[derive(Clone)]
pub struct Authenticator {
    key: [u8; KEY_LEN],
    keyed: bool,
    last_counter: u32,
}

impl fmt::Debug for Authenticator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Authenticator")
            .field("keyed", &self.keyed)
            .field("last_counter", &self.last_counter)
            .finish_non_exhaustive()
    }
}

impl Default for Authenticator {
    fn default() -> Self {
        Self::new()
    }
}

impl Authenticator {
    /// No key (all zero bits).
    pub const fn new() -> Self {
        Authenticator {
            key: [0; KEY_LEN],
            keyed: false,
            last_counter: 0,
        }
    }

    /// Sets the key (`None`: none, and the old one is wiped) and the
    /// counter of the last accepted upload: the next must be above it.
    pub fn set_key(&mut self, key: Option<[u8; KEY_LEN]>, last_counter: u32) {
        self.keyed = key.is_some();
        self.key = key.unwrap_or([0; KEY_LEN]);
        self.last_counter = last_counter;
    }

    /// Whether there is a key.
    pub fn is_keyed(&self) -> bool {
        self.keyed
    }

    /// The counter of the last accepted upload (or the one it was set to).
    pub fn last_counter(&self) -> u32 {
        self.last_counter
    }

    /// Whether an upload of `kind` with `content` may be applied, given its
    /// `(counter, tag)` if it came with one. The tag is checked before the
    /// counter, so that only an authentic upload is ever called a replay.
    pub fn check(
        &self,
        kind: UploadKind,
        proof: Option<(u32, &[u8; TAG_LEN])>,
        content: &[u8],
    ) -> Result<(), AuthError> {
        match (self.keyed, proof) {
            (false, None) => Ok(()),
            (false, Some(_)) => Err(AuthError::NoKey),
            (true, None) => Err(AuthError::Missing),
            (true, Some((counter, tag))) => {
                if !verify(&self.key, kind, counter, content, tag) {
                    Err(AuthError::BadTag)
                } else if counter <= self.last_counter {
                    Err(AuthError::Replayed)
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Records that the upload with `counter`, which passed
    /// [`Authenticator::check`], was applied: from now on a counter must be
    /// above it.
    pub fn accept(&mut self, counter: u32) {
        self.last_counter = self.last_counter.max(counter);
    }
}
