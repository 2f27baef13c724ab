//! The unit tests' random source: Marsaglia's xorshift64 (13, 7, 17),
//! deterministic and dependency-free, so a failing case replays from its
//! seed.

/// A xorshift64 state; never zero.
pub(crate) struct XorShift(u64);

impl XorShift {
    /// The generator started at `seed` (zero is replaced by one: xorshift
    /// stays at zero).
    pub(crate) fn new(seed: u64) -> Self {
        XorShift(seed.max(1))
    }

    /// The next state.
    pub(crate) fn next_u64(&mut self) -> u64 {
        let mut s = self.0;
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        self.0 = s;
        s
    }

    /// Uniform in `[-1, 1)` from the top 53 bits.
    pub(crate) fn signed_unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}
