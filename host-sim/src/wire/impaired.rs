//! The faulty wire between the host and the node: every frame (a serial
//! frame, an SLCAN line) passes through [`Wire::pass`], which may lose it
//! or flip bits in it, and [`Wire::garbage`] makes the flood.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use serde::Serialize;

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

/// A span of a run, s from its start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Window {
    /// Start, s.
    pub from_s: f64,
    /// End, s (exclusive).
    pub to_s: f64,
}

impl Window {
    /// Whether `t` lies in the window.
    pub fn contains(&self, t: f64) -> bool {
        t >= self.from_s && t < self.to_s
    }
}

/// Faults of the byte link. Drops and corruption act in both directions;
/// the flood and the silence on the host's side only.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LinkFaults {
    /// Probability that a frame (a serial frame, an SLCAN line) is lost.
    pub drop: f64,
    /// Probability that a byte has one of its bits flipped.
    pub corrupt: f64,
    /// Random bytes the host's link carries each sample besides the
    /// protocol ([`LINE_RATE_BYTES`]: all a 115 200 baud line holds).
    pub flood_bytes: usize,
    /// The host sends nothing during this window (its estimator or its
    /// process is gone); the node's commands still reach the drive.
    pub host_silent: Option<Window>,
}

/// Bytes a 115 200 baud line (8N1) carries in one 100 ms sample.
pub const LINE_RATE_BYTES: usize = 1_152;
