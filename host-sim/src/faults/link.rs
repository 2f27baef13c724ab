//! The faulty wire between the host and the node: every frame (a serial
//! frame, an SLCAN line) passes through [`Wire::pass`], which may lose it
//! or flip bits in it, and [`Wire::garbage`] makes the flood.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::scenarios::LinkFaults;

/// One direction of the link with its faults and its own random stream.
#[derive(Debug)]
pub struct Wire {
    faults: LinkFaults,
    rng: ChaCha8Rng,
    /// Frames lost.
    pub dropped: usize,
    /// Bits flipped.
    pub flipped: usize,
}

impl Wire {
    /// A wire with `faults`, its draws fixed by `seed`.
    pub fn new(faults: LinkFaults, seed: u64) -> Self {
        Wire {
            faults,
            rng: ChaCha8Rng::seed_from_u64(seed),
            dropped: 0,
            flipped: 0,
        }
    }

    /// Appends `frame` to `out` as it arrives: not at all, or with some
    /// bits flipped.
    pub fn pass(&mut self, frame: &[u8], out: &mut Vec<u8>) {
        if self.faults.drop > 0.0 && self.rng.random::<f64>() < self.faults.drop {
            self.dropped += 1;
            return;
        }
        for &b in frame {
            let flip = self.faults.corrupt > 0.0 && self.rng.random::<f64>() < self.faults.corrupt;
            if flip {
                self.flipped += 1;
                out.push(b ^ (1 << self.rng.random_range(0..8u32)));
            } else {
                out.push(b);
            }
        }
    }

    /// `n` bytes of garbage in bursts of 1 to 400 random bytes, each ended
    /// by `end` (the link's delimiter, as a babbling sender's frames end):
    /// bursts longer than any frame and delimiters inside them included.
    pub fn garbage(&mut self, n: usize, end: u8) -> Vec<u8> {
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let len = self.rng.random_range(1..=400usize).min(n - out.len());
            for _ in 1..len {
                out.push(self.rng.random::<u8>());
            }
            out.push(end);
        }
        out
    }

    /// A draw in `[0, 1)` from this wire's stream, for the faults of the
    /// estimates that travel on it.
    pub fn chance(&mut self) -> f64 {
        self.rng.random::<f64>()
    }

    /// An angle in `[0, 2π)`.
    pub fn angle(&mut self) -> f64 {
        self.rng.random_range(0.0..std::f64::consts::TAU)
    }
}
