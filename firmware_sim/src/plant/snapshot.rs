//! The rig as the external instruments (load cell, motion capture) see it.
//!
//! The plant writes one [`RigSnapshot`] per internal step into a
//! [`SharedSnapshot`]; the peripheral servers (`serve::rdt`, `serve::netft_can`,
//! `serve::natnet`) only read and encode it. Noise, bias drift and marker
//! occlusions are already applied by the plant, so the snapshot holds what the
//! instruments *measure*, not the ground truth.

/// What the external instruments (load cell, mocap) observe of the rig at one instant.
#[derive(Clone, Debug, Default)]
pub struct RigSnapshot {
    /// Plant time of this snapshot, seconds since the emulator's boot.
    pub t_s: f64,
    /// Measured resultant grasp force Fx, Fy, Fz in the gripper frame, N (noise and bias drift included).
    pub force_n: [f64; 3],
    /// Measured resultant torque Tx, Ty, Tz about the load cell origin, N·m.
    pub torque_nm: [f64; 3],
    /// Measured marker positions in the gripper frame, mm; 10 per finger, finger-major order.
    pub markers_mm: Vec<[f64; 3]>,
    /// `false` where the marker is occluded in this frame (its position is then stale).
    pub marker_visible: Vec<bool>,
    /// The load cell's sensing range is exceeded (RDT status bit 30).
    pub overload: bool,
}

/// Shared, latest-value handle the peripheral servers read from (and, in virtual time, are stepped with).
pub type SharedSnapshot = std::sync::Arc<std::sync::Mutex<RigSnapshot>>;
