//! The world the controller drives in: the simulated robot and its
//! terrains, the courses, the logged data, and the helpers every layer above
//! reports with (order statistics, progress output). Nothing here knows of
//! learning or control.

pub mod course;
pub mod dataset;
pub mod plant;
pub mod progress;
pub mod stats;
