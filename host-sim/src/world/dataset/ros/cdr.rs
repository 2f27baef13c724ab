//! A message's CDR bytes as rosbag2 stores them: the 4-byte encapsulation
//! header (`00 01 00 00` for little-endian plain CDR, `00 00 00 00` for
//! big-endian), then the fields by `cdr-encoding`, aligned from the byte
//! after the header.

use std::fmt;

use byteorder::{BigEndian, LittleEndian};
use serde::{Deserialize, Serialize};

/// Why a message's bytes do not decode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CdrError {
    /// Fewer than the header's 4 bytes.
    Short(usize),
    /// An encapsulation other than plain CDR (e.g. a parameter list or
    /// XCDR2), by its two identifier bytes.
    Encapsulation([u8; 2]),
    /// The fields do not decode as the type (the decoder's message).
    Fields(String),
}

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Short(n) => write!(f, "{n} bytes: shorter than the CDR header"),
            Self::Encapsulation([a, b]) => write!(
                f,
                "CDR encapsulation {a:02x} {b:02x} is not plain CDR (00 00 or 00 01)"
            ),
            Self::Fields(m) => write!(f, "the fields do not decode: {m}"),
        }
    }
}

impl std::error::Error for CdrError {}

/// The message as little-endian CDR with its encapsulation header (what
/// ROS 2 publishes on a little-endian machine).
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    // Serialising our own structs to a vector fails only for a sequence of
    // unknown length, which no message here has.
    let body = cdr_encoding::to_vec::<T, LittleEndian>(message)
        .unwrap_or_else(|e| panic!("CDR encoding of a message struct failed: {e}"));
    out.extend_from_slice(&body);
    out
}

/// Decodes a message from its CDR bytes (either byte order).
pub fn decode<T: for<'de> Deserialize<'de>>(data: &[u8]) -> Result<T, CdrError> {
    let (header, body) = data
        .split_first_chunk::<4>()
        .ok_or(CdrError::Short(data.len()))?;
    let fields = |e: cdr_encoding::Error| CdrError::Fields(e.to_string());
    match [header[0], header[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, LittleEndian>(body)
            .map(|(m, _)| m)
            .map_err(fields),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, BigEndian>(body)
            .map(|(m, _)| m)
            .map_err(fields),
        other => Err(CdrError::Encapsulation(other)),
    }
}

#[cfg(test)]
mod tests {
    use super::super::messages::{Header, Odometry, Path, Pose, PoseStamped, Time, Twist};
    use super::*;

    #[test]
    fn odometry_round_trips_and_lays_out_as_ros_2() {
        let mut odom = Odometry {
            header: Header::at(1_500_000_001, "odom"),
            child_frame_id: "base_link".into(),
            ..Odometry::default()
        };
        odom.pose.pose = Pose::planar(1.0, -2.0, 0.5);
        odom.twist.twist = Twist::planar(0.7, -0.1);
        odom.pose.covariance.0[35] = 0.25;
        let bytes = encode(&odom);
        // After the encapsulation: stamp (8), "odom" (4 + 5, padded to
        // 20), "base_link" (4 + 10, padded to 40 for the first float64).
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&bytes[4..12], &[1, 0, 0, 0, 0x01, 0x65, 0xcd, 0x1d]);
        assert_eq!(&bytes[12..16], &5u32.to_le_bytes());
        assert_eq!(&bytes[16..21], b"odom\0");
        let float_start = 4 + 40;
        assert_eq!(float_start % 8, 4, "offset counts from after the header");
        assert_eq!(
            &bytes[float_start..float_start + 8],
            &1.0f64.to_le_bytes(),
            "pose.position.x"
        );
        // 7 + 36 + 6 + 36 float64 after the strings.
        assert_eq!(bytes.len(), float_start + 8 * (7 + 36 + 6 + 36));
        let back: Odometry = decode(&bytes).expect("decodes");
        assert_eq!(back, odom);
        assert_eq!(
            back.header.stamp,
            Time {
                sec: 1,
                nanosec: 500_000_001
            }
        );
    }

    #[test]
    fn big_endian_decodes_and_other_encapsulations_are_named() {
        let path = Path {
            header: Header::at(7, "map"),
            poses: vec![PoseStamped {
                header: Header::at(8, "map"),
                pose: Pose::planar(3.0, 4.0, 0.0),
            }],
        };
        let mut be = vec![0x00, 0x00, 0x00, 0x00];
        be.extend(cdr_encoding::to_vec::<_, BigEndian>(&path).expect("encodes"));
        assert_eq!(decode::<Path>(&be).expect("big-endian"), path);
        let mut pl = encode(&path);
        pl[1] = 0x03;
        assert_eq!(
            decode::<Path>(&pl),
            Err(CdrError::Encapsulation([0x00, 0x03]))
        );
        assert_eq!(decode::<Path>(&[0, 1]), Err(CdrError::Short(2)));
        assert!(matches!(
            decode::<Path>(&encode(&path)[..20]),
            Err(CdrError::Fields(_))
        ));
    }
}
