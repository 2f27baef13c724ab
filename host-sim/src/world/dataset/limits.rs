//! The commands the robot accepts, in the core's form: `[Interval<f64>; 2]`,
//! speed then turn rate (the order of [`Channel::index`](infeat::Channel::index)),
//! as the controller takes them; their default, and the named fields they
//! are serialised as.

use infeat::{Channel, Interval};

/// The default command limits: `v_cmd ∈ [−0.5, 1.6]` m/s, `ω_cmd ∈ [−1, 1]`
/// rad/s.
pub const DEFAULT_COMMAND_LIMITS: [Interval<f64>; 2] = [
    Interval { lo: -0.5, hi: 1.6 },
    Interval { lo: -1.0, hi: 1.0 },
];

/// The channel's limits; `None` unless finite and ordered (what
/// [`Interval::new`] checks).
pub fn channel_limits(limits: &[Interval<f64>; 2], channel: Channel) -> Option<Interval<f64>> {
    let l = limits[channel.index()];
    Interval::new(l.lo, l.hi)
}

/// Command limits as serde sees them (`#[serde(with = "as_fields")]`): a
/// struct `CommandLimits` of `v_min`, `v_max`, `omega_min` and `omega_max`
/// (a TOML table, a JSON object), read back unchecked as the other fields
/// of a configuration are.
pub(super) mod as_fields {
    use infeat::Interval;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(rename = "CommandLimits")]
    struct Fields {
        v_min: f64,
        v_max: f64,
        omega_min: f64,
        omega_max: f64,
    }

    pub(crate) fn serialize<S: Serializer>(
        limits: &[Interval<f64>; 2],
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        let [speed, turn_rate] = limits;
        Fields {
            v_min: speed.lo,
            v_max: speed.hi,
            omega_min: turn_rate.lo,
            omega_max: turn_rate.hi,
        }
        .serialize(serializer)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<[Interval<f64>; 2], D::Error> {
        let f = Fields::deserialize(deserializer)?;
        Ok([
            Interval {
                lo: f.v_min,
                hi: f.v_max,
            },
            Interval {
                lo: f.omega_min,
                hi: f.omega_max,
            },
        ])
    }
}
