//! The physical model of the rig: regulators, fingers, sensors, markers, load cell.
pub mod snapshot;

pub use snapshot::{RigSnapshot, SharedSnapshot};
