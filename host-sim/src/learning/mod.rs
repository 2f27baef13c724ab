//! Learning offline: the input-feature networks trained from a log, the
//! initial online models fitted to it, and the model file that carries both
//! to a controller.

pub mod jobs;
pub mod model_file;
pub mod model_set;
pub mod training;
