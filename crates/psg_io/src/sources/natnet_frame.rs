//! NatNet FRAMEOFDATA, the per-frame mocap payload (docs/hardware.md §5; the SDK's
//! `NatNetClient.py` 4.1 unpacker). Pure codec, no I/O.
//!
//! ```text
//! u32 frame_number
//! marker sets     : count [size] { cstr name, u32 n, n × f32[3] }
//! legacy markers  : count [size] { f32[3] }
//! rigid bodies    : count [size] { i32 id, f32[3] pos, f32[4] quat, f32 error, u16 params }
//! skeletons       : count [size] ...        (skipped by size)
//! assets (≥ 4.1)  : count  size  ...        (skipped by size)
//! labeled markers : count [size] { u32 id, f32[3] pos, f32 size, u16 params, f32 residual }
//! force plates    : count [size] ...        (skipped by size)
//! devices         : count [size] ...        (skipped by size)
//! suffix          : u32 timecode, u32 sub, f64 timestamp, u64 mid-exposure, u64 received,
//!                   u64 transmit, [u32 precision s, u32 precision frac (≥ 4.0)], u16 params
//! ```
//! `[size]` is the u32 byte size of the list, present from 4.1. Positions are metres.
use super::natnet::{Cursor, NatNetError, PutLe, Version};

/// Labelled-marker `params` bits.
pub mod marker_params {
    pub const OCCLUDED: u16 = 0x01;
    pub const POINT_CLOUD_SOLVED: u16 = 0x02;
    pub const MODEL_SOLVED: u16 = 0x04;
    pub const HAS_MODEL: u16 = 0x08;
    pub const UNLABELED: u16 = 0x10;
    pub const ACTIVE: u16 = 0x20;
}

/// Positions of one marker set, in its MODELDEF order.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MarkerSetData {
    /// The set's name (matches a MODELDEF marker set).
    pub name: String,
    /// Marker positions, metres.
    pub positions: Vec<[f32; 3]>,
}

/// One rigid body's pose.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct RigidBodyData {
    /// Streaming id.
    pub id: i32,
    /// Position, metres.
    pub position: [f32; 3],
    /// Orientation quaternion qx, qy, qz, qw.
    pub orientation: [f32; 4],
    /// Mean marker error, metres.
    pub mean_error: f32,
    /// Bit 0: tracking valid.
    pub params: u16,
}

/// One labelled marker.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct LabeledMarker {
    /// `model_id << 16 | marker_id`.
    pub id: u32,
    /// Position, metres.
    pub position: [f32; 3],
    /// Marker diameter, metres.
    pub size: f32,
    /// [`marker_params`] bits.
    pub params: u16,
    /// Residual, metres.
    pub residual: f32,
}

impl LabeledMarker {
    /// The model (rigid body / marker set) this marker belongs to.
    pub fn model_id(&self) -> u16 {
        (self.id >> 16) as u16
    }
    /// The marker's index within its model, from 1.
    pub fn marker_id(&self) -> u16 {
        (self.id & 0xFFFF) as u16
    }
    /// True when Motive could not see the marker in this frame.
    pub fn occluded(&self) -> bool {
        self.params & marker_params::OCCLUDED != 0
    }
}

/// Timing and state trailer of a frame.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct FrameSuffix {
    /// SMPTE timecode.
    pub timecode: u32,
    /// Timecode sub-frame.
    pub timecode_sub: u32,
    /// Seconds since the server started streaming.
    pub timestamp: f64,
    /// High-resolution clock at mid-exposure (ticks, see `ServerInfo::high_res_clock_hz`).
    pub stamp_camera_mid_exposure: u64,
    /// High-resolution clock when the camera data arrived.
    pub stamp_data_received: u64,
    /// High-resolution clock when the frame was sent.
    pub stamp_transmit: u64,
    /// Precision timestamp, whole seconds (≥ 4.0; 0 when not available).
    pub precision_timestamp_s: u32,
    /// Precision timestamp, fraction.
    pub precision_timestamp_frac: u32,
    /// Bit 0 recording, bit 1 tracked models changed.
    pub params: u16,
}

/// One decoded FRAMEOFDATA.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct FrameOfData {
    /// Motive's frame counter (gaps = lost frames).
    pub frame_number: u32,
    /// Marker sets.
    pub marker_sets: Vec<MarkerSetData>,
    /// Legacy unlabelled ("other") markers, metres.
    pub unlabeled_markers: Vec<[f32; 3]>,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBodyData>,
    /// Labelled markers.
    pub labeled_markers: Vec<LabeledMarker>,
    /// Timing trailer.
    pub suffix: FrameSuffix,
}

const RIGID_BODY_LEN: usize = 4 + 12 + 16 + 4 + 2;
const LABELED_MARKER_LEN: usize = 4 + 12 + 4 + 2 + 4;

/// Writes a list: count, a size placeholder, the items, then the patched size.
fn put_list<T>(out: &mut Vec<u8>, items: &[T], mut put: impl FnMut(&mut Vec<u8>, &T)) {
    out.put_u32(items.len() as u32);
    let size_at = out.len();
    out.put_u32(0);
    let start = out.len();
    items.iter().for_each(|item| put(out, item));
    let size = (out.len() - start) as u32;
    out[size_at..size_at + 4].copy_from_slice(&size.to_le_bytes());
}

impl FrameOfData {
    /// The NatNet 4.1 payload (skeletons, assets, force plates and devices empty).
    pub fn encode_payload(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(64 + 40 * self.labeled_markers.len());
        out.put_u32(self.frame_number);
        put_list(&mut out, &self.marker_sets, |o, set| {
            o.put_cstr(&set.name);
            o.put_u32(set.positions.len() as u32);
            set.positions.iter().for_each(|p| o.put_vec3(p));
        });
        put_list(&mut out, &self.unlabeled_markers, |o, p| o.put_vec3(p));
        put_list(&mut out, &self.rigid_bodies, |o, rb| {
            o.put_u32(rb.id as u32);
            o.put_vec3(&rb.position);
            rb.orientation.iter().for_each(|q| o.put_f32(*q));
            o.put_f32(rb.mean_error);
            o.put_u16(rb.params);
        });
        put_list::<()>(&mut out, &[], |_, _| {}); // skeletons
        put_list::<()>(&mut out, &[], |_, _| {}); // assets
        put_list(&mut out, &self.labeled_markers, |o, m| {
            o.put_u32(m.id);
            o.put_vec3(&m.position);
            o.put_f32(m.size);
            o.put_u16(m.params);
            o.put_f32(m.residual);
        });
        put_list::<()>(&mut out, &[], |_, _| {}); // force plates
        put_list::<()>(&mut out, &[], |_, _| {}); // devices
        let s = &self.suffix;
        out.put_u32(s.timecode);
        out.put_u32(s.timecode_sub);
        out.extend_from_slice(&s.timestamp.to_le_bytes());
        out.extend_from_slice(&s.stamp_camera_mid_exposure.to_le_bytes());
        out.extend_from_slice(&s.stamp_data_received.to_le_bytes());
        out.extend_from_slice(&s.stamp_transmit.to_le_bytes());
        out.put_u32(s.precision_timestamp_s);
        out.put_u32(s.precision_timestamp_frac);
        out.put_u16(s.params);
        out
    }

    /// Parse a FRAMEOFDATA payload streamed at protocol `version` (≥ 3.0).
    /// Every count is bounded by the bytes left, every 4.1 list size is checked
    /// against what its elements occupy, and nothing may trail the suffix.
    pub fn decode_payload(payload: &[u8], version: Version) -> Result<Self, NatNetError> {
        if version < Version::new(3, 0) {
            return Err(NatNetError::Unsupported {
                list: "frame (protocol < 3.0)",
                version,
            });
        }
        let mut c = Cursor::new(payload);
        let mut frame = FrameOfData {
            frame_number: c.u32("frame_number")?,
            ..Default::default()
        };
        frame.marker_sets = list(&mut c, version, "marker_sets", 5, |c| {
            let name = c.cstr("marker_set.name")?;
            let n = c.count("marker_set.count", 12)?;
            let positions = (0..n)
                .map(|_| c.vec3("marker_set.position"))
                .collect::<Result<_, _>>()?;
            Ok(MarkerSetData { name, positions })
        })?;
        frame.unlabeled_markers = list(&mut c, version, "unlabeled_markers", 12, |c| {
            c.vec3("unlabeled.position")
        })?;
        frame.rigid_bodies = list(&mut c, version, "rigid_bodies", RIGID_BODY_LEN, |c| {
            Ok(RigidBodyData {
                id: c.i32("rigid_body.id")?,
                position: c.vec3("rigid_body.position")?,
                orientation: [
                    c.f32("rigid_body.qx")?,
                    c.f32("rigid_body.qy")?,
                    c.f32("rigid_body.qz")?,
                    c.f32("rigid_body.qw")?,
                ],
                mean_error: c.f32("rigid_body.mean_error")?,
                params: c.u16("rigid_body.params")?,
            })
        })?;
        skip_list(&mut c, version, "skeletons")?;
        if version.has_list_sizes() {
            skip_list(&mut c, version, "assets")?;
        }
        frame.labeled_markers = list(
            &mut c,
            version,
            "labeled_markers",
            LABELED_MARKER_LEN,
            |c| {
                Ok(LabeledMarker {
                    id: c.u32("labeled_marker.id")?,
                    position: c.vec3("labeled_marker.position")?,
                    size: c.f32("labeled_marker.size")?,
                    params: c.u16("labeled_marker.params")?,
                    residual: c.f32("labeled_marker.residual")?,
                })
            },
        )?;
        skip_list(&mut c, version, "force_plates")?;
        skip_list(&mut c, version, "devices")?;
        let s = &mut frame.suffix;
        s.timecode = c.u32("suffix.timecode")?;
        s.timecode_sub = c.u32("suffix.timecode_sub")?;
        s.timestamp = c.f64("suffix.timestamp")?;
        s.stamp_camera_mid_exposure = c.u64("suffix.stamp_camera_mid_exposure")?;
        s.stamp_data_received = c.u64("suffix.stamp_data_received")?;
        s.stamp_transmit = c.u64("suffix.stamp_transmit")?;
        if version >= Version::new(4, 0) {
            s.precision_timestamp_s = c.u32("suffix.precision_timestamp_s")?;
            s.precision_timestamp_frac = c.u32("suffix.precision_timestamp_frac")?;
        }
        s.params = c.u16("suffix.params")?;
        c.finish("FRAMEOFDATA")?;
        Ok(frame)
    }
}

/// Read `count [size] items`; from 4.1 the items must fill the declared size exactly.
fn list<T>(
    c: &mut Cursor<'_>,
    version: Version,
    name: &'static str,
    min_item: usize,
    mut item: impl FnMut(&mut Cursor<'_>) -> Result<T, NatNetError>,
) -> Result<Vec<T>, NatNetError> {
    let n = c.count(name, min_item)?;
    let declared = if version.has_list_sizes() {
        Some(c.u32(name)? as usize)
    } else {
        None
    };
    let start = c.pos();
    let items = (0..n).map(|_| item(c)).collect::<Result<Vec<_>, _>>()?;
    if let Some(declared) = declared {
        let actual = c.pos() - start;
        if actual != declared {
            return Err(NatNetError::ListSize {
                list: name,
                declared,
                actual,
            });
        }
    }
    Ok(items)
}

/// Skip a list this decoder does not read: by its size from 4.1, else it must be empty.
fn skip_list(c: &mut Cursor<'_>, version: Version, name: &'static str) -> Result<(), NatNetError> {
    let n = c.u32(name)?;
    if version.has_list_sizes() {
        let size = c.u32(name)? as usize;
        c.take(size, name)?;
    } else if n != 0 {
        return Err(NatNetError::Unsupported {
            list: name,
            version,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_frame() -> FrameOfData {
        FrameOfData {
            frame_number: 42,
            marker_sets: vec![MarkerSetData {
                name: "finger1".into(),
                positions: vec![[0.01, 0.02, 0.03], [0.04, 0.05, 0.06]],
            }],
            unlabeled_markers: vec![[1.0, 2.0, 3.0]],
            rigid_bodies: vec![RigidBodyData {
                id: 1,
                position: [0.1, 0.2, 0.3],
                orientation: [0.0, 0.0, 0.0, 1.0],
                mean_error: 0.0001,
                params: 1,
            }],
            labeled_markers: vec![
                LabeledMarker {
                    id: (1 << 16) | 1,
                    position: [0.01, 0.02, 0.03],
                    size: 0.004,
                    params: marker_params::HAS_MODEL,
                    residual: 0.0002,
                },
                LabeledMarker {
                    id: (1 << 16) | 2,
                    position: [0.0; 3],
                    size: 0.004,
                    params: marker_params::OCCLUDED | marker_params::HAS_MODEL,
                    residual: 0.0,
                },
            ],
            suffix: FrameSuffix {
                timecode: 0,
                timecode_sub: 0,
                timestamp: 0.35,
                stamp_camera_mid_exposure: 350_000,
                stamp_data_received: 351_000,
                stamp_transmit: 352_000,
                precision_timestamp_s: 0,
                precision_timestamp_frac: 0,
                params: 0,
            },
        }
    }

    #[test]
    fn frame_round_trips_at_4_1() {
        let f = sample_frame();
        let bytes = f.encode_payload();
        let back = FrameOfData::decode_payload(&bytes, Version::V4_1).unwrap();
        assert_eq!(back, f);
        assert_eq!(back.labeled_markers[1].model_id(), 1);
        assert_eq!(back.labeled_markers[1].marker_id(), 2);
        assert!(back.labeled_markers[1].occluded() && !back.labeled_markers[0].occluded());
    }

    #[test]
    fn every_truncation_is_a_typed_error() {
        let bytes = sample_frame().encode_payload();
        for cut in 0..bytes.len() {
            assert!(
                FrameOfData::decode_payload(&bytes[..cut], Version::V4_1).is_err(),
                "cut at {cut}"
            );
        }
        let mut long = bytes.clone();
        long.push(0);
        assert!(matches!(
            FrameOfData::decode_payload(&long, Version::V4_1),
            Err(NatNetError::Trailing { .. })
        ));
    }

    #[test]
    fn a_lying_list_size_is_rejected() {
        let mut bytes = sample_frame().encode_payload();
        // frame# (4) + marker set count (4): the marker set list's byte size.
        let size = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
        bytes[8..12].copy_from_slice(&(size + 1).to_le_bytes());
        assert!(matches!(
            FrameOfData::decode_payload(&bytes, Version::V4_1),
            Err(NatNetError::ListSize {
                list: "marker_sets",
                ..
            })
        ));
    }

    #[test]
    fn a_huge_count_is_rejected_without_allocating() {
        let mut bytes = sample_frame().encode_payload();
        bytes[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            FrameOfData::decode_payload(&bytes, Version::V4_1),
            Err(NatNetError::Truncated { .. })
        ));
    }
}
