//! The dataset features a rig records, and the sampler column each comes from.
//!
//! A recording of robot `psg` (3 fingers) or `psf` (one finger bending in the
//! x-z plane) has, in this order: `pressure_i` and `flex_i` per finger (from
//! the PSoC, channel `i - 1`), `marker_fF_mMM_A` per marker coordinate (from
//! the mocap) and `force_A` (from the load cell). Python builds its dataset
//! layout and its row mapping from [`rig_features`] (through
//! `psg._psg_io.feature_names` / `feature_columns`), so a column renamed here
//! is renamed there.
use crate::loadcell;
use crate::psoc::channel_names;

/// The robots a rig can be (the emulator's `robot = "..."`).
pub const ROBOTS: [&str; 2] = ["psg", "psf"];

/// What a robot's recording is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RigLayout {
    /// Fingers, one pressure channel and one flex sensor each.
    pub fingers: usize,
    /// Mocap markers along each finger.
    pub markers_per_finger: usize,
    /// The marker coordinates recorded (a planar finger drops `y`).
    pub marker_axes: &'static [&'static str],
    /// The force axes recorded.
    pub force_axes: &'static [&'static str],
}

const XYZ: &[&str] = &["x", "y", "z"];
const XZ: &[&str] = &["x", "z"];

impl RigLayout {
    /// The layout of robot `name`, `None` for an unknown name.
    pub fn for_robot(name: &str) -> Option<RigLayout> {
        match name {
            "psg" => Some(RigLayout {
                fingers: 3,
                markers_per_finger: 10,
                marker_axes: XYZ,
                force_axes: XYZ,
            }),
            "psf" => Some(RigLayout {
                fingers: 1,
                markers_per_finger: 10,
                marker_axes: XZ,
                force_axes: XZ,
            }),
            _ => None,
        }
    }

    /// `(feature, sampler column)` of every feature, in dataset column order.
    pub fn features(&self) -> Vec<(String, String)> {
        let n = self.fingers;
        let psoc = channel_names(n); // pressure0..n, flex0..n, ...
        let mut out = Vec::new();
        let (pressures, flexes) = (&psoc[..n], &psoc[n..2 * n]);
        for (kind, columns) in [("pressure", pressures), ("flex", flexes)] {
            for (i, column) in columns.iter().enumerate() {
                out.push((format!("{kind}_{}", i + 1), format!("psoc.{column}")));
            }
        }
        for f in 1..=n {
            for m in 1..=self.markers_per_finger {
                for a in self.marker_axes {
                    out.push((
                        format!("marker_f{f}_m{m:02}_{a}"),
                        format!("mocap.{}", marker_channel(f, m, a)),
                    ));
                }
            }
        }
        for a in self.force_axes {
            let axis = XYZ
                .iter()
                .position(|x| x == a)
                .expect("force axes are x, y or z");
            out.push((
                format!("force_{a}"),
                format!("loadcell.{}", loadcell::CHANNELS[axis]),
            ));
        }
        out
    }
}

/// The sampler columns of the duties last commanded to each of `n_channels`
/// channels (`psoc.cmd_duty0` ...), recorded as the dataset's `duty_i` columns.
pub fn commanded_duty_columns(n_channels: usize) -> Vec<String> {
    channel_names(n_channels)[5 * n_channels..6 * n_channels]
        .iter()
        .map(|c| format!("psoc.{c}"))
        .collect()
}

/// The mocap channel of one marker coordinate (1-based finger and marker): the
/// one place the name is made (the NatNet source and the feature map use it).
pub fn marker_channel(finger: usize, marker: usize, axis: &str) -> String {
    format!("f{finger}_m{marker:02}_{axis}_mm")
}

/// `(feature, sampler column)` of robot `name`'s recording; `None` if unknown.
pub fn rig_features(name: &str) -> Option<Vec<(String, String)>> {
    RigLayout::for_robot(name).map(|l| l.features())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gripper_records_99_features_and_the_finger_24() {
        let psg = rig_features("psg").unwrap();
        assert_eq!(psg.len(), 3 + 3 + 90 + 3);
        assert_eq!(psg[0], ("pressure_1".into(), "psoc.pressure0_kpa".into()));
        assert_eq!(psg[3], ("flex_1".into(), "psoc.flex0_v".into()));
        assert_eq!(
            psg[6],
            ("marker_f1_m01_x".into(), "mocap.f1_m01_x_mm".into())
        );
        assert_eq!(psg[98], ("force_z".into(), "loadcell.fz_n".into()));
        let psf = rig_features("psf").unwrap();
        assert_eq!(psf.len(), 1 + 1 + 20 + 2);
        assert_eq!(
            psf[3],
            ("marker_f1_m01_z".into(), "mocap.f1_m01_z_mm".into())
        );
        assert!(rig_features("octopus").is_none());
        assert_eq!(
            commanded_duty_columns(2),
            vec!["psoc.cmd_duty0", "psoc.cmd_duty1"]
        );
    }
}
