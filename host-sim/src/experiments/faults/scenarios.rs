//! The table of fault scenarios: what each one does to the link, the state
//! estimates, the plant or the requests, and what the node owes it (a
//! controlled stop, a recovery).
//!
//! Every fault starts within the first 20 s of a run, so that a short run
//! (the test suite's) exercises each one; the rest of the lap shows what
//! the fault left behind.

use serde::Serialize;

pub use crate::wire::impaired::{LinkFaults, Window, LINE_RATE_BYTES};

const fn window(from_s: f64, to_s: f64) -> Window {
    Window { from_s, to_s }
}

/// The link a scenario drives the node over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LinkKind {
    /// COBS frames (`docs/PROTOCOL.md`), as on the firmware's UART0.
    Serial,
    /// CAN frames (`docs/infeat.dbc`) as SLCAN lines, as on its UART1.
    Can,
}

/// What happens to the state estimates on their way to the node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimateFault {
    /// Nothing.
    None,
    /// Each estimate is sent twice with this probability (the same frame).
    Duplicated(f64),
    /// Each estimate is held back by `delay_ms` with this probability.
    Delayed {
        /// Probability per estimate.
        probability: f64,
        /// How long, ms.
        delay_ms: u64,
    },
    /// Each estimate is, with this probability, sent after the next one.
    Reordered(f64),
    /// With this probability the estimated position jumps by `jump_m` in a
    /// random direction (a localisation outlier).
    Outliers {
        /// Probability per estimate.
        probability: f64,
        /// Size of the jump, m.
        jump_m: f64,
    },
    /// NaN in the estimate with this probability, and throughout `burst`.
    NotANumber {
        /// Probability per estimate.
        probability: f64,
        /// An outage of the estimator.
        burst: Window,
    },
    /// The estimate repeats its last value exactly during the window.
    Frozen(Window),
}

/// What happens to the robot itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantFault {
    /// Nothing.
    None,
    /// The ground turns into the plant file's `terrain` at `at_s`.
    TerrainChange {
        /// When, s.
        at_s: f64,
        /// A preset of the plant file (`training`, `test`, `snow`).
        terrain: &'static str,
    },
    /// The motors' torque limit is this fraction of the vehicle's (a heavy
    /// load, a weak battery): the tracks saturate under the commands.
    TorqueLimit(f64),
}

/// A request the host makes during the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// None.
    None,
    /// A model upload is committed after half its chunks at `at_s` (and
    /// refused as short); the host uploads the whole file 5 s later.
    ModelUploadCutOff {
        /// When, s.
        at_s: f64,
    },
    /// A whole model upload whose announced CRC is wrong, at `at_s`.
    ModelUploadBadChecksum {
        /// When, s.
        at_s: f64,
    },
    /// Configurations out of range at `at_s`, one per sample: reversed
    /// and infinite command limits, a NaN weight, a negative command
    /// step, a stop ramp beyond the command step, a zero watchdog, speed
    /// and turn-rate limits ten times the model file's, speed limits
    /// without zero; then a good one.
    ConfigOutOfRange {
        /// When, s.
        at_s: f64,
    },
}

/// The course a scenario drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Course {
    /// The demo's 82 m test loop.
    Test,
    /// 15 m out, a U-turn of 1 m radius, 15 m back.
    Hairpin,
    /// A figure eight that crosses itself at its start.
    SelfCrossing,
}

/// One scenario of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    /// Its name in `faults.json`.
    pub name: &'static str,
    /// What it does, in a line.
    pub summary: &'static str,
    /// The link.
    pub link: LinkKind,
    /// The course.
    pub course: Course,
    /// Faults of the link.
    pub link_faults: LinkFaults,
    /// Faults of the state estimates.
    pub estimate: EstimateFault,
    /// Faults of the plant.
    pub plant: PlantFault,
    /// A request during the run.
    pub request: Request,
    /// Whether the node owes a controlled stop (a watchdog trip or the
    /// fallback's stop ramp).
    pub stop_due: bool,
    /// The disturbance the node must recover from; `recovery_s` counts
    /// from its end.
    pub disturbance: Option<Window>,
}

const CLEAN: Scenario = Scenario {
    name: "",
    summary: "",
    link: LinkKind::Serial,
    course: Course::Test,
    link_faults: LinkFaults {
        drop: 0.0,
        corrupt: 0.0,
        flood_bytes: 0,
        host_silent: None,
    },
    estimate: EstimateFault::None,
    plant: PlantFault::None,
    request: Request::None,
    stop_due: false,
    disturbance: None,
};

const fn drops(p: f64) -> LinkFaults {
    LinkFaults {
        drop: p,
        ..CLEAN.link_faults
    }
}

const CORRUPT: LinkFaults = LinkFaults {
    corrupt: 1e-3,
    ..CLEAN.link_faults
};

const FLOOD: LinkFaults = LinkFaults {
    flood_bytes: LINE_RATE_BYTES,
    ..CLEAN.link_faults
};

const HOST_LOSS: Window = window(8.0, 9.0);

const SILENT: LinkFaults = LinkFaults {
    host_silent: Some(HOST_LOSS),
    ..CLEAN.link_faults
};

/// The table, in the order `faults.json` lists it.
pub fn table() -> Vec<Scenario> {
    let nan_burst = window(10.0, 14.0);
    let frozen = window(6.0, 11.0);
    let mut t = vec![
        Scenario {
            name: "baseline",
            summary: "no fault: the reference lap",
            ..CLEAN
        },
        Scenario {
            name: "frames-dropped-1pct",
            summary: "1 % of the frames lost, both ways",
            link_faults: drops(0.01),
            ..CLEAN
        },
        Scenario {
            name: "frames-dropped-10pct",
            summary: "10 % of the frames lost, both ways",
            link_faults: drops(0.10),
            ..CLEAN
        },
        Scenario {
            name: "bytes-corrupted",
            summary: "one bit in 8 000 flipped, both ways",
            link_faults: CORRUPT,
            ..CLEAN
        },
        Scenario {
            name: "garbage-flood",
            summary: "random bytes at line rate (1 152 per sample) around the frames",
            link_faults: FLOOD,
            ..CLEAN
        },
        Scenario {
            name: "estimates-duplicated",
            summary: "10 % of the state estimates arrive twice",
            estimate: EstimateFault::Duplicated(0.10),
            ..CLEAN
        },
        Scenario {
            name: "estimates-delayed",
            summary: "20 % of the state estimates 150 ms late",
            estimate: EstimateFault::Delayed {
                probability: 0.20,
                delay_ms: 150,
            },
            ..CLEAN
        },
        Scenario {
            name: "estimates-reordered",
            summary: "10 % of the state estimates swapped with the next",
            estimate: EstimateFault::Reordered(0.10),
            ..CLEAN
        },
        Scenario {
            name: "localisation-outliers",
            summary: "2 % of the positions off by 2 m",
            estimate: EstimateFault::Outliers {
                probability: 0.02,
                jump_m: 2.0,
            },
            ..CLEAN
        },
        Scenario {
            name: "localisation-nan",
            summary: "5 % of the estimates NaN, and all for 4 s from 10 s",
            estimate: EstimateFault::NotANumber {
                probability: 0.05,
                burst: nan_burst,
            },
            stop_due: true,
            disturbance: Some(nan_burst),
            ..CLEAN
        },
        Scenario {
            name: "sensor-frozen",
            summary: "the estimate repeats exactly for 5 s from 6 s",
            estimate: EstimateFault::Frozen(frozen),
            stop_due: true,
            disturbance: Some(frozen),
            ..CLEAN
        },
        Scenario {
            name: "host-lost-1s",
            summary: "nothing from the host for 1 s from 8 s",
            link_faults: SILENT,
            stop_due: true,
            disturbance: Some(HOST_LOSS),
            ..CLEAN
        },
        Scenario {
            name: "terrain-change",
            summary: "the ground turns to snow at 8 s",
            plant: PlantFault::TerrainChange {
                at_s: 8.0,
                terrain: "snow",
            },
            ..CLEAN
        },
        Scenario {
            name: "actuator-saturation",
            summary: "the motors' torque limit cut to 40 %",
            plant: PlantFault::TorqueLimit(0.4),
            ..CLEAN
        },
        Scenario {
            name: "model-upload-cut-off",
            summary:
                "a model upload committed after half its chunks at 5 s; another file whole at 10 s",
            request: Request::ModelUploadCutOff { at_s: 5.0 },
            ..CLEAN
        },
        Scenario {
            name: "model-upload-bad-checksum",
            summary: "a model upload with a wrong CRC at 5 s",
            request: Request::ModelUploadBadChecksum { at_s: 5.0 },
            ..CLEAN
        },
        Scenario {
            name: "config-out-of-range",
            summary: "nine configurations out of range from 5 s, then a good one",
            request: Request::ConfigOutOfRange { at_s: 5.0 },
            ..CLEAN
        },
        Scenario {
            name: "path-hairpin",
            summary: "a path with a U-turn of 1 m radius",
            course: Course::Hairpin,
            ..CLEAN
        },
        Scenario {
            name: "path-self-crossing",
            summary: "a figure-eight path that crosses itself",
            course: Course::SelfCrossing,
            ..CLEAN
        },
    ];
    let can = [
        ("can-baseline", "no fault, over CAN", CLEAN.link_faults),
        (
            "can-frames-dropped-1pct",
            "1 % of the SLCAN lines lost, both ways",
            drops(0.01),
        ),
        (
            "can-frames-dropped-10pct",
            "10 % of the SLCAN lines lost, both ways",
            drops(0.10),
        ),
        (
            "can-bytes-corrupted",
            "one bit in 8 000 of the SLCAN text flipped, both ways",
            CORRUPT,
        ),
        (
            "can-garbage-flood",
            "random bytes at line rate on the SLCAN line",
            FLOOD,
        ),
        (
            "can-host-lost-1s",
            "nothing from the host for 1 s from 8 s, over CAN",
            SILENT,
        ),
    ];
    for (name, summary, link_faults) in can {
        let silent = link_faults.host_silent.is_some();
        t.push(Scenario {
            name,
            summary,
            link: LinkKind::Can,
            link_faults,
            stop_due: silent,
            disturbance: link_faults.host_silent,
            ..CLEAN
        });
    }
    t.push(Scenario {
        name: "can-model-upload-bad-checksum",
        summary: "a model upload with a wrong CRC at 5 s, as CAN transfers",
        link: LinkKind::Can,
        request: Request::ModelUploadBadChecksum { at_s: 5.0 },
        ..CLEAN
    });
    t
}

/// Whether a scenario can run against the firmware in QEMU, and why not.
///
/// The fault bench on the chip drives in lockstep: each estimate is
/// answered before the plant moves, and the firmware's clock runs at the
/// host's pace. A fault timed on the bench's virtual clock is not the same
/// fault there, and a frame lost on the way would leave the drive waiting.
pub fn on_chip(s: &Scenario) -> Result<(), &'static str> {
    let timed = matches!(
        s.estimate,
        EstimateFault::Delayed { .. } | EstimateFault::Reordered(_)
    ) || s.link_faults.host_silent.is_some();
    if timed {
        return Err(
            "its fault is timed on the bench's virtual clock (a delay, a reordering, \
                    a silence); in QEMU the firmware's clock runs at the host's pace, so it \
                    would be another fault",
        );
    }
    if s.link_faults.drop > 0.0 || s.link_faults.corrupt > 0.0 {
        return Err(
            "a frame lost or corrupted on the way leaves the lockstep drive waiting \
                    for an answer that does not come, while the firmware's clock runs on \
                    (its watchdog would trip where the bench's virtual clock's does not)",
        );
    }
    Ok(())
}

/// Whether a scenario stresses the control step (the estimates made NaN
/// or frozen, the plant changed or saturated, a model upload, a garbage
/// flood), or is the plain course they are measured against: the set the
/// firmware in QEMU runs by default.
pub fn stresses_the_step(s: &Scenario) -> bool {
    let plain = s.link_faults == CLEAN.link_faults
        && s.estimate == EstimateFault::None
        && s.plant == PlantFault::None
        && s.request == Request::None
        && s.course == Course::Test;
    plain
        || matches!(
            s.estimate,
            EstimateFault::NotANumber { .. } | EstimateFault::Frozen(_)
        )
        || s.plant != PlantFault::None
        || matches!(
            s.request,
            Request::ModelUploadCutOff { .. } | Request::ModelUploadBadChecksum { .. }
        )
        || s.link_faults.flood_bytes > 0
}
