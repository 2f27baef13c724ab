//! Collecting bytes up to a delimiter into fixed storage: the part the
//! serial frame decoder and the SLCAN line decoder share. An input longer
//! than the storage is marked and dropped whole at its delimiter, so the
//! next one starts clean.

/// What a byte did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pushed {
    /// Stored (or dropped, past the storage); the input goes on.
    More,
    /// A delimiter ended an input of this many bytes (in
    /// [`Delimited::bytes`]).
    Ended(usize),
    /// A delimiter ended an empty input.
    Empty,
    /// A delimiter ended an input longer than the storage.
    Overflowed,
}

/// Bytes up to the next delimiter, at most `N` of them.
#[derive(Debug, Clone)]
pub struct Delimited<const N: usize> {
    buf: [u8; N],
    len: usize,
    overflow: bool,
}

impl<const N: usize> Default for Delimited<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Delimited<N> {
    /// Empty.
    pub const fn new() -> Self {
        Delimited {
            buf: [0; N],
            len: 0,
            overflow: false,
        }
    }

    /// Takes `byte`, which ends the input when `delimiter` says so.
    pub fn push(&mut self, byte: u8, delimiter: bool) -> Pushed {
        if !delimiter {
            if self.len < N {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflow = true;
            }
            return Pushed::More;
        }
        let (len, overflow) = (self.len, self.overflow);
        self.len = 0;
        self.overflow = false;
        if overflow {
            Pushed::Overflowed
        } else if len == 0 {
            Pushed::Empty
        } else {
            Pushed::Ended(len)
        }
    }

    /// The storage; after [`Pushed::Ended`]`(n)` its first `n` bytes are the
    /// input (until the next push).
    pub fn bytes_mut(&mut self) -> &mut [u8; N] {
        &mut self.buf
    }

    /// The storage, as [`Self::bytes_mut`].
    pub fn bytes(&self) -> &[u8; N] {
        &self.buf
    }
}
