//! `firmware_sim`: the software PSoC emulator and the rig's physical model.
pub mod plant;
pub mod serve;
