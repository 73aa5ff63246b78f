//! The PSoC firmware over its HAL, and the HAL emulated on the plant.
pub mod emulated_hal;
#[allow(clippy::module_inception)]
pub mod firmware;
pub mod hal;

pub use firmware::{BoardInfo, Firmware, FirmwareStats, State};
pub use hal::{AdcInput, Hal};
