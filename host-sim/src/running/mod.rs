//! Running a controller in closed loop on the simulated robot, the
//! baseline it is held against (pure pursuit), a run's metrics, and the
//! scenario files that describe a run.

pub mod closed_loop;
pub mod metrics;
pub mod pure_pursuit;
pub mod scenario;
