//! The CAN frame and the messages of `docs/infeat.dbc` as data (classic
//! CAN 2.0, 11-bit ids, at most 8 bytes; scaled integer signals,
//! little-endian (Intel)), and how a signal is packed into a frame and read
//! back out of it.
//!
//! The bottom of the CAN side, below both [`super::can`] (the single-frame
//! messages and the receiver, which re-exports all of this: its public
//! paths are `protocol::can::…`) and [`super::can_transfer`] (the segmented
//! transfers).

/// A classic CAN data frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CanFrame {
    /// 11-bit identifier.
    pub id: u16,
    /// Data length, 0–8.
    pub len: u8,
    /// Data; bytes past `len` are zero.
    pub data: [u8; 8],
}

impl CanFrame {
    /// The data bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.data[..usize::from(self.len.min(8))]
    }
}

/// One signal of a message, as the DBC file defines it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signal {
    /// Name in the DBC file.
    pub name: &'static str,
    /// Start bit (little-endian numbering).
    pub start: u8,
    /// Length in bits.
    pub bits: u8,
    /// Two's-complement signed.
    pub signed: bool,
    /// Physical = raw · scale + offset.
    pub scale: f64,
    /// See `scale`.
    pub offset: f64,
}

/// One message of the DBC file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MessageSpec {
    /// 11-bit identifier.
    pub id: u16,
    /// Name in the DBC file.
    pub name: &'static str,
    /// Data length.
    pub len: u8,
    /// Its signals, in the file's order.
    pub signals: &'static [Signal],
}

const fn sig(name: &'static str, start: u8, bits: u8, signed: bool, scale: f64) -> Signal {
    Signal {
        name,
        start,
        bits,
        signed,
        scale,
        offset: 0.0,
    }
}

/// `STATE_POSE`.
pub const STATE_POSE: MessageSpec = MessageSpec {
    id: 0x100,
    name: "STATE_POSE",
    len: 8,
    signals: &[sig("x", 0, 32, true, 1e-4), sig("y", 32, 32, true, 1e-4)],
};
/// `STATE_TWIST`.
pub const STATE_TWIST: MessageSpec = MessageSpec {
    id: 0x101,
    name: "STATE_TWIST",
    len: 8,
    signals: &[
        sig("theta", 0, 16, true, 1e-4),
        sig("v", 16, 16, true, 1e-3),
        sig("omega", 32, 16, true, 1e-3),
        sig("seq", 48, 16, false, 1.0),
    ],
};
/// `MODE`.
pub const MODE: MessageSpec = MessageSpec {
    id: 0x110,
    name: "MODE",
    len: 1,
    signals: &[sig("mode", 0, 8, false, 1.0)],
};
/// `HOST_HEARTBEAT`.
pub const HOST_HEARTBEAT: MessageSpec = MessageSpec {
    id: 0x111,
    name: "HOST_HEARTBEAT",
    len: 4,
    signals: &[sig("uptime_ms", 0, 32, false, 1.0)],
};
/// `TRANSFER_START`: the first frame of a segmented transfer
/// ([`super::can_transfer`]).
pub const TRANSFER_START: MessageSpec = MessageSpec {
    id: 0x120,
    name: "TRANSFER_START",
    len: 8,
    signals: &[
        sig("transfer", 0, 8, false, 1.0),
        sig("message", 8, 8, false, 1.0),
        sig("length", 16, 16, false, 1.0),
        sig("crc", 32, 32, false, 1.0),
    ],
};
/// `TRANSFER_DATA`: six payload bytes of a segmented transfer, as the raw
/// value of the 48-bit `data` signal (its bytes in order).
pub const TRANSFER_DATA: MessageSpec = MessageSpec {
    id: 0x121,
    name: "TRANSFER_DATA",
    len: 8,
    signals: &[
        sig("transfer", 0, 8, false, 1.0),
        sig("index", 8, 8, false, 1.0),
        sig("data", 16, 48, false, 1.0),
    ],
};
/// `COMMAND`.
pub const COMMAND: MessageSpec = MessageSpec {
    id: 0x200,
    name: "COMMAND",
    len: 7,
    signals: &[
        sig("v_cmd", 0, 16, true, 1e-3),
        sig("omega_cmd", 16, 16, true, 1e-3),
        sig("answers", 32, 16, false, 1.0),
        sig("flags", 48, 8, false, 1.0),
    ],
};
/// `TELEMETRY`.
pub const TELEMETRY: MessageSpec = MessageSpec {
    id: 0x210,
    name: "TELEMETRY",
    len: 8,
    signals: &[
        sig("active", 0, 8, false, 1.0),
        sig("solver_status", 8, 8, false, 1.0),
        sig("qp_iterations", 16, 16, false, 1.0),
        sig("step_us", 32, 32, false, 1.0),
    ],
};
/// `TELEMETRY_PATH`.
pub const TELEMETRY_PATH: MessageSpec = MessageSpec {
    id: 0x211,
    name: "TELEMETRY_PATH",
    len: 8,
    signals: &[
        sig("progress", 0, 32, true, 1e-3),
        sig("lateral_error", 32, 16, true, 1e-4),
        sig("answers", 48, 16, false, 1.0),
    ],
};
/// `NODE_ACK`.
pub const NODE_ACK: MessageSpec = MessageSpec {
    id: 0x220,
    name: "NODE_ACK",
    len: 4,
    signals: &[
        sig("request", 0, 8, false, 1.0),
        sig("seq", 8, 16, false, 1.0),
        sig("code", 24, 8, false, 1.0),
    ],
};
/// `NODE_TRANSFER_START`: the first frame of a segmented transfer from the
/// node (a node message that does not fit one frame: its description),
/// laid out as [`TRANSFER_START`].
pub const NODE_TRANSFER_START: MessageSpec = MessageSpec {
    id: 0x230,
    name: "NODE_TRANSFER_START",
    ..TRANSFER_START
};
/// `NODE_TRANSFER_DATA`: six payload bytes of a transfer from the node,
/// laid out as [`TRANSFER_DATA`].
pub const NODE_TRANSFER_DATA: MessageSpec = MessageSpec {
    id: 0x231,
    name: "NODE_TRANSFER_DATA",
    ..TRANSFER_DATA
};
/// `NODE_HEARTBEAT`.
pub const NODE_HEARTBEAT: MessageSpec = MessageSpec {
    id: 0x300,
    name: "NODE_HEARTBEAT",
    len: 7,
    signals: &[
        sig("uptime_ms", 0, 32, false, 1.0),
        sig("health", 32, 8, false, 1.0),
        sig("mode", 40, 8, false, 1.0),
        sig("version", 48, 8, false, 1.0),
    ],
};

/// Every message of `docs/infeat.dbc`, in the file's order.
pub const MESSAGES: [MessageSpec; 13] = [
    STATE_POSE,
    STATE_TWIST,
    MODE,
    HOST_HEARTBEAT,
    TRANSFER_START,
    TRANSFER_DATA,
    COMMAND,
    TELEMETRY,
    TELEMETRY_PATH,
    NODE_ACK,
    NODE_TRANSFER_START,
    NODE_TRANSFER_DATA,
    NODE_HEARTBEAT,
];

impl Signal {
    fn raw_range(&self) -> (i64, i64) {
        if self.signed {
            (-(1i64 << (self.bits - 1)), (1i64 << (self.bits - 1)) - 1)
        } else {
            (0, (1i64 << self.bits) - 1)
        }
    }

    /// Whether the most negative raw value means *not available* (signed
    /// signals with a fractional scale: the state's and the command's).
    fn has_marker(&self) -> bool {
        self.signed && self.scale != 1.0
    }

    /// The raw value of physical value `x`: rounded, saturated to the
    /// signal's range; NaN gives the most negative raw value, which a
    /// finite value never gets where it is the *not available* marker.
    pub fn raw_of(&self, x: f64) -> i64 {
        let (mut lo, hi) = self.raw_range();
        if x.is_nan() {
            return lo;
        }
        if self.has_marker() {
            lo += 1;
        }
        let r = libm::round((x - self.offset) / self.scale);
        if r <= lo as f64 {
            lo
        } else if r >= hi as f64 {
            hi
        } else {
            r as i64
        }
    }

    /// The physical value of a raw value (NaN for the *not available*
    /// marker of a signed signal with a fractional scale).
    pub fn value_of(&self, raw: i64) -> f64 {
        if self.has_marker() && raw == self.raw_range().0 {
            return f64::NAN;
        }
        raw as f64 * self.scale + self.offset
    }

    /// Writes `raw` into `data`.
    pub fn pack(&self, raw: i64, data: &mut [u8; 8]) {
        let mask = if self.bits >= 64 {
            u64::MAX
        } else {
            (1u64 << self.bits) - 1
        };
        let bits = (raw as u64) & mask;
        let mut word = u64::from_le_bytes(*data);
        word &= !(mask << self.start);
        word |= bits << self.start;
        *data = word.to_le_bytes();
    }

    /// Reads the raw value from `data`.
    pub fn unpack(&self, data: &[u8; 8]) -> i64 {
        let mask = if self.bits >= 64 {
            u64::MAX
        } else {
            (1u64 << self.bits) - 1
        };
        let bits = (u64::from_le_bytes(*data) >> self.start) & mask;
        if self.signed && bits >> (self.bits - 1) & 1 == 1 {
            (bits | !mask) as i64
        } else {
            bits as i64
        }
    }
}

impl MessageSpec {
    /// A frame of this message with physical `values` (in signal order).
    pub fn encode(&self, values: &[f64]) -> CanFrame {
        let mut data = [0u8; 8];
        for (s, &v) in self.signals.iter().zip(values) {
            s.pack(s.raw_of(v), &mut data);
        }
        CanFrame {
            id: self.id,
            len: self.len,
            data,
        }
    }

    /// The physical values of a frame of this message (in signal order);
    /// `None` if the id or length differ.
    pub fn decode<const K: usize>(&self, frame: &CanFrame) -> Option<[f64; K]> {
        if frame.id != self.id || frame.len != self.len || self.signals.len() != K {
            return None;
        }
        let mut out = [0.0; K];
        for (o, s) in out.iter_mut().zip(self.signals) {
            *o = s.value_of(s.unpack(&frame.data));
        }
        Some(out)
    }
}
