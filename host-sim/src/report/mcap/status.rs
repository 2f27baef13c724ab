//! `infeat_msgs/msg/ControllerStatus`: the controller's own figures at one
//! sample, a message of our own whose definition goes into the file as its
//! schema, so that any ROS 2 tool decodes it without our package.

use serde::{Deserialize, Serialize};

use crate::world::dataset::ros::definitions::definition_of;
use crate::world::dataset::ros::{Header, RosMessage};

/// The message's own definition (its fields, commented).
pub const STATUS_TEXT: &str = "\
# The controller's state at one sample, as infeat logs it.
std_msgs/Header header
# Signed lateral error of the true position from the course, m.
float64 lateral_error
# The lateral error the controller computed from its measurement, m.
float64 lateral_error_measured
# Heading error of the true pose against the course's tangent, rad.
float64 heading_error
# Progress of the true position along the course, m.
float64 progress
# How the command was made: optimal, fallback1, fallback2, stopping or finished.
string mode
# Index of the active candidate model in candidates.
uint32 active
# The active candidate's name.
string active_model
# The candidate models' names.
string[] candidates
# Posterior probability of each candidate (model selection).
float64[] posterior
";

/// One sample's status.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ControllerStatus {
    /// Stamp.
    pub header: Header,
    /// Signed lateral error of the true position, m.
    pub lateral_error: f64,
    /// The controller's own lateral error, m.
    pub lateral_error_measured: f64,
    /// Heading error, rad.
    pub heading_error: f64,
    /// Progress along the course, m.
    pub progress: f64,
    /// The step's mode.
    pub mode: String,
    /// Index of the active candidate.
    pub active: u32,
    /// Its name.
    pub active_model: String,
    /// The candidates' names.
    pub candidates: Vec<String>,
    /// Their posterior probabilities.
    pub posterior: Vec<f64>,
}

impl RosMessage for ControllerStatus {
    const NAME: &'static str = "infeat_msgs/msg/ControllerStatus";

    fn definition() -> String {
        definition_of(STATUS_TEXT, &["std_msgs/Header"])
    }
}
