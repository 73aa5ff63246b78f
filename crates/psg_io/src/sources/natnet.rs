//! OptiTrack NatNet: message framing, server info and model definitions
//! (docs/hardware.md §5; the FRAMEOFDATA layout is in [`super::natnet_frame`]).
//! Pure codec, no I/O. Little-endian throughout.
//!
//! Every datagram is `u16 message_id | u16 payload_size | payload`. In unicast
//! the client sends CONNECT to the server's command port (1510); the server
//! answers SERVERINFO, then MODELDEF on request, and streams FRAMEOFDATA to
//! the client's socket while the client keeps sending KEEPALIVE.
//!
//! From protocol 4.1 every list count in MODELDEF and FRAMEOFDATA is followed
//! by a u32 byte size of the list, which lets a decoder skip what it does not
//! know and lets us check what it does.

/// Motive's default command port (unicast: frames come back to the client's command socket).
pub const COMMAND_PORT: u16 = 1510;
/// Datagram header: u16 message id + u16 payload size.
pub const HEADER_LEN: usize = 4;
/// Length of the NUL-padded application name in SERVERINFO.
pub const APP_NAME_LEN: usize = 256;
/// Payload of the SDK's CONNECT ("Ping", then the requested version at 265..269).
pub const CONNECT_PAYLOAD_LEN: usize = 270;

/// Message ids.
pub mod msg {
    pub const CONNECT: u16 = 0;
    pub const SERVERINFO: u16 = 1;
    pub const REQUEST: u16 = 2;
    pub const RESPONSE: u16 = 3;
    pub const REQUEST_MODELDEF: u16 = 4;
    pub const MODELDEF: u16 = 5;
    pub const REQUEST_FRAMEOFDATA: u16 = 6;
    pub const FRAMEOFDATA: u16 = 7;
    pub const MESSAGESTRING: u16 = 8;
    pub const DISCONNECT: u16 = 9;
    pub const KEEPALIVE: u16 = 10;
    pub const UNRECOGNIZED_REQUEST: u16 = 100;
}

/// A NatNet protocol (or application) version, `major.minor.build.revision`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Version(pub [u8; 4]);

impl Version {
    /// The version this crate encodes and the emulator serves.
    pub const V4_1: Version = Version([4, 1, 0, 0]);

    /// `major.minor.0.0`.
    pub fn new(major: u8, minor: u8) -> Self {
        Version([major, minor, 0, 0])
    }

    /// True from 4.1 on: lists carry their byte size.
    pub fn has_list_sizes(self) -> bool {
        self >= Version::V4_1
    }
}

/// Why a NatNet datagram was rejected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum NatNetError {
    /// The packet ends before a field it must hold.
    #[error("NatNet packet truncated: {field} needs {need} bytes at offset {at}, {have} left")]
    Truncated {
        field: &'static str,
        at: usize,
        need: usize,
        have: usize,
    },
    /// The header's payload size disagrees with the datagram.
    #[error("NatNet header says {declared} payload bytes, datagram holds {actual}")]
    PayloadSize { declared: usize, actual: usize },
    /// The message id is not the one the caller expected or is not defined.
    #[error("unexpected NatNet message id {0}")]
    UnexpectedMessage(u16),
    /// A 4.1 list whose declared byte size is not what its elements occupy.
    #[error("NatNet {list} list declares {declared} bytes but its elements occupy {actual}")]
    ListSize {
        list: &'static str,
        declared: usize,
        actual: usize,
    },
    /// Bytes left over after the last field.
    #[error("NatNet {what} has {extra} trailing bytes")]
    Trailing { what: &'static str, extra: usize },
    /// A string without its NUL terminator, or not UTF-8.
    #[error("NatNet string in {field} is not NUL-terminated UTF-8")]
    BadString { field: &'static str },
    /// A list this decoder cannot skip before protocol 4.1 (no byte sizes).
    #[error("NatNet {version:?}: cannot skip a non-empty {list} list")]
    Unsupported {
        list: &'static str,
        version: Version,
    },
    /// A payload too large for the u16 size field (encoding).
    #[error("NatNet payload of {len} bytes exceeds 65535")]
    TooLarge { len: usize },
}

/// Little-endian reader over one payload; every read is bounds-checked.
#[derive(Clone, Debug)]
pub(crate) struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Cursor { bytes, pos: 0 }
    }

    pub(crate) fn pos(&self) -> usize {
        self.pos
    }

    pub(crate) fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    pub(crate) fn take(
        &mut self,
        need: usize,
        field: &'static str,
    ) -> Result<&'a [u8], NatNetError> {
        if need > self.remaining() {
            return Err(NatNetError::Truncated {
                field,
                at: self.pos,
                need,
                have: self.remaining(),
            });
        }
        let out = &self.bytes[self.pos..self.pos + need];
        self.pos += need;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], NatNetError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, field)?);
        Ok(out)
    }

    pub(crate) fn u16(&mut self, field: &'static str) -> Result<u16, NatNetError> {
        self.array(field).map(u16::from_le_bytes)
    }
    pub(crate) fn u32(&mut self, field: &'static str) -> Result<u32, NatNetError> {
        self.array(field).map(u32::from_le_bytes)
    }
    pub(crate) fn i32(&mut self, field: &'static str) -> Result<i32, NatNetError> {
        self.array(field).map(i32::from_le_bytes)
    }
    pub(crate) fn u64(&mut self, field: &'static str) -> Result<u64, NatNetError> {
        self.array(field).map(u64::from_le_bytes)
    }
    pub(crate) fn f32(&mut self, field: &'static str) -> Result<f32, NatNetError> {
        self.array(field).map(f32::from_le_bytes)
    }
    pub(crate) fn f64(&mut self, field: &'static str) -> Result<f64, NatNetError> {
        self.array(field).map(f64::from_le_bytes)
    }
    pub(crate) fn vec3(&mut self, field: &'static str) -> Result<[f32; 3], NatNetError> {
        Ok([self.f32(field)?, self.f32(field)?, self.f32(field)?])
    }

    /// A NUL-terminated UTF-8 string.
    pub(crate) fn cstr(&mut self, field: &'static str) -> Result<String, NatNetError> {
        let rest = &self.bytes[self.pos..];
        let end = rest
            .iter()
            .position(|&b| b == 0)
            .ok_or(NatNetError::BadString { field })?;
        let s = std::str::from_utf8(&rest[..end]).map_err(|_| NatNetError::BadString { field })?;
        self.pos += end + 1;
        Ok(s.to_string())
    }

    /// A list count that cannot be larger than what the rest of the packet could hold
    /// (`min_item` bytes each), so a corrupt count never drives a huge allocation.
    pub(crate) fn count(
        &mut self,
        field: &'static str,
        min_item: usize,
    ) -> Result<usize, NatNetError> {
        let at = self.pos;
        let n = self.u32(field)? as usize;
        let need = n.saturating_mul(min_item.max(1));
        if need > self.remaining() {
            return Err(NatNetError::Truncated {
                field,
                at,
                need,
                have: self.remaining(),
            });
        }
        Ok(n)
    }

    pub(crate) fn finish(&self, what: &'static str) -> Result<(), NatNetError> {
        match self.remaining() {
            0 => Ok(()),
            extra => Err(NatNetError::Trailing { what, extra }),
        }
    }
}

/// Little-endian writer helpers.
pub(crate) trait PutLe {
    fn put_u16(&mut self, v: u16);
    fn put_u32(&mut self, v: u32);
    fn put_f32(&mut self, v: f32);
    fn put_cstr(&mut self, s: &str);
    fn put_vec3(&mut self, v: &[f32; 3]);
}

impl PutLe for Vec<u8> {
    fn put_u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_f32(&mut self, v: f32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_cstr(&mut self, s: &str) {
        // An interior NUL would end the string early on the wire: cut it there.
        self.extend(s.bytes().take_while(|&b| b != 0));
        self.push(0);
    }
    fn put_vec3(&mut self, v: &[f32; 3]) {
        v.iter().for_each(|x| self.put_f32(*x));
    }
}

/// One datagram: header plus payload.
pub fn encode_message(message_id: u16, payload: &[u8]) -> Result<Vec<u8>, NatNetError> {
    let size =
        u16::try_from(payload.len()).map_err(|_| NatNetError::TooLarge { len: payload.len() })?;
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.put_u16(message_id);
    out.put_u16(size);
    out.extend_from_slice(payload);
    Ok(out)
}

/// Split a datagram into message id and payload. Bytes after the declared
/// payload are ignored (the SDK client appends a NUL to every request).
pub fn split_message(packet: &[u8]) -> Result<(u16, &[u8]), NatNetError> {
    let mut c = Cursor::new(packet);
    let id = c.u16("message_id")?;
    let size = c.u16("payload_size")? as usize;
    if size > c.remaining() {
        return Err(NatNetError::PayloadSize {
            declared: size,
            actual: c.remaining(),
        });
    }
    Ok((id, &packet[HEADER_LEN..HEADER_LEN + size]))
}

/// The SDK's CONNECT datagram asking for protocol `version`.
pub fn encode_connect(version: Version) -> Vec<u8> {
    let mut payload = vec![0u8; CONNECT_PAYLOAD_LEN];
    payload[..4].copy_from_slice(b"Ping");
    payload[265..269].copy_from_slice(&version.0);
    encode_message(msg::CONNECT, &payload).expect("270 bytes fit")
}

/// The version a CONNECT payload asks for, when it carries one (the SDK form).
pub fn connect_requested_version(payload: &[u8]) -> Option<Version> {
    let v = payload.get(265..269)?;
    let v = Version([v[0], v[1], v[2], v[3]]);
    (v.0[0] != 0).then_some(v)
}

/// A header-only request (KEEPALIVE, REQUEST_MODELDEF, REQUEST_FRAMEOFDATA, DISCONNECT).
pub fn encode_request(message_id: u16) -> Vec<u8> {
    encode_message(message_id, &[]).expect("empty payload")
}

/// SERVERINFO: who the server is and which protocol it streams.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServerInfo {
    /// Application name (at most 255 bytes on the wire).
    pub app_name: String,
    /// The application's version.
    pub server_version: Version,
    /// The NatNet protocol the frames follow.
    pub natnet_version: Version,
    /// Ticks per second of the frame suffix's high-resolution stamps (NatNet ≥ 3.0).
    pub high_res_clock_hz: Option<u64>,
    /// The server's data port (unicast: unused, frames come to the command socket).
    pub data_port: Option<u16>,
    /// Whether the server streams multicast (the emulator never does).
    pub multicast: Option<bool>,
}

impl ServerInfo {
    /// The payload: 256-byte name, 2 × 4-byte versions, then clock, data port,
    /// multicast flag and group (as the SDK's `sSender_Server`).
    pub fn encode_payload(&self) -> Vec<u8> {
        let mut out = vec![0u8; APP_NAME_LEN];
        let name = self.app_name.as_bytes();
        let n = name.len().min(APP_NAME_LEN - 1);
        out[..n].copy_from_slice(&name[..n]);
        out.extend_from_slice(&self.server_version.0);
        out.extend_from_slice(&self.natnet_version.0);
        if let Some(hz) = self.high_res_clock_hz {
            out.extend_from_slice(&hz.to_le_bytes());
            out.put_u16(self.data_port.unwrap_or(0));
            out.push(u8::from(self.multicast.unwrap_or(false)));
            out.extend_from_slice(&[0; 4]);
        }
        out
    }

    /// Parse a SERVERINFO payload (at least name and versions).
    pub fn decode_payload(payload: &[u8]) -> Result<Self, NatNetError> {
        let mut c = Cursor::new(payload);
        let name = c.take(APP_NAME_LEN, "app_name")?;
        let end = name
            .iter()
            .position(|&b| b == 0)
            .ok_or(NatNetError::BadString { field: "app_name" })?;
        let app_name = std::str::from_utf8(&name[..end])
            .map_err(|_| NatNetError::BadString { field: "app_name" })?
            .to_string();
        let server_version = Version(c.array("server_version")?);
        let natnet_version = Version(c.array("natnet_version")?);
        let (mut high_res_clock_hz, mut data_port, mut multicast) = (None, None, None);
        if c.remaining() > 0 {
            high_res_clock_hz = Some(c.u64("high_res_clock_hz")?);
            data_port = Some(c.u16("data_port")?);
            multicast = Some(c.take(1, "is_multicast")?[0] != 0);
            c.take(4, "multicast_group")?;
        }
        c.finish("SERVERINFO")?;
        Ok(ServerInfo {
            app_name,
            server_version,
            natnet_version,
            high_res_clock_hz,
            data_port,
            multicast,
        })
    }
}

/// Data description type codes in MODELDEF.
pub mod description_kind {
    pub const MARKER_SET: u32 = 0;
    pub const RIGID_BODY: u32 = 1;
    pub const SKELETON: u32 = 2;
    pub const FORCE_PLATE: u32 = 3;
    pub const DEVICE: u32 = 4;
    pub const CAMERA: u32 = 5;
    pub const ASSET: u32 = 6;
}

/// One marker of a rigid body description (NatNet ≥ 4.0 layout).
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBodyMarker {
    /// Offset from the body's origin, metres.
    pub offset: [f32; 3],
    /// Active-marker label (0 for passive markers).
    pub active_label: i32,
    /// Marker name.
    pub name: String,
}

/// One entry of MODELDEF.
#[derive(Clone, Debug, PartialEq)]
pub enum DataDescription {
    /// A named set of markers; frames carry their positions in this order.
    MarkerSet {
        name: String,
        marker_names: Vec<String>,
    },
    /// A rigid body (id = the model id in labelled marker ids).
    RigidBody {
        name: String,
        id: i32,
        parent_id: i32,
        offset: [f32; 3],
        markers: Vec<RigidBodyMarker>,
    },
    /// Any other kind (skeleton, force plate, camera, asset...), kept as raw bytes.
    Other { kind: u32, body: Vec<u8> },
}

impl DataDescription {
    fn kind(&self) -> u32 {
        match self {
            DataDescription::MarkerSet { .. } => description_kind::MARKER_SET,
            DataDescription::RigidBody { .. } => description_kind::RIGID_BODY,
            DataDescription::Other { kind, .. } => *kind,
        }
    }

    fn encode_body(&self) -> Vec<u8> {
        let mut out = Vec::new();
        match self {
            DataDescription::MarkerSet { name, marker_names } => {
                out.put_cstr(name);
                out.put_u32(marker_names.len() as u32);
                marker_names.iter().for_each(|m| out.put_cstr(m));
            }
            DataDescription::RigidBody {
                name,
                id,
                parent_id,
                offset,
                markers,
            } => {
                out.put_cstr(name);
                out.put_u32(*id as u32);
                out.put_u32(*parent_id as u32);
                out.put_vec3(offset);
                out.put_u32(markers.len() as u32);
                markers.iter().for_each(|m| out.put_vec3(&m.offset));
                markers
                    .iter()
                    .for_each(|m| out.put_u32(m.active_label as u32));
                markers.iter().for_each(|m| out.put_cstr(&m.name));
            }
            DataDescription::Other { body, .. } => out.extend_from_slice(body),
        }
        out
    }

    fn decode_body(kind: u32, body: &[u8]) -> Result<Self, NatNetError> {
        let mut c = Cursor::new(body);
        let d = match kind {
            description_kind::MARKER_SET => {
                let name = c.cstr("marker_set.name")?;
                let n = c.count("marker_set.count", 1)?;
                let marker_names = (0..n)
                    .map(|_| c.cstr("marker_set.marker_name"))
                    .collect::<Result<_, _>>()?;
                DataDescription::MarkerSet { name, marker_names }
            }
            description_kind::RIGID_BODY => {
                let name = c.cstr("rigid_body.name")?;
                let id = c.i32("rigid_body.id")?;
                let parent_id = c.i32("rigid_body.parent_id")?;
                let offset = c.vec3("rigid_body.offset")?;
                let n = c.count("rigid_body.marker_count", 17)?;
                let offsets = (0..n)
                    .map(|_| c.vec3("rigid_body.marker_offset"))
                    .collect::<Result<Vec<_>, _>>()?;
                let labels = (0..n)
                    .map(|_| c.i32("rigid_body.active_label"))
                    .collect::<Result<Vec<_>, _>>()?;
                let names = (0..n)
                    .map(|_| c.cstr("rigid_body.marker_name"))
                    .collect::<Result<Vec<_>, _>>()?;
                let markers = offsets
                    .into_iter()
                    .zip(labels)
                    .zip(names)
                    .map(|((offset, active_label), name)| RigidBodyMarker {
                        offset,
                        active_label,
                        name,
                    })
                    .collect();
                DataDescription::RigidBody {
                    name,
                    id,
                    parent_id,
                    offset,
                    markers,
                }
            }
            kind => {
                return Ok(DataDescription::Other {
                    kind,
                    body: body.to_vec(),
                })
            }
        };
        c.finish("data description")?;
        Ok(d)
    }
}

/// MODELDEF: the descriptions of everything the frames carry (NatNet 4.1 layout).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ModelDef {
    /// In stream order.
    pub descriptions: Vec<DataDescription>,
}

impl ModelDef {
    /// The 4.1 payload: count, then per entry kind, byte size and body.
    pub fn encode_payload(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.put_u32(self.descriptions.len() as u32);
        for d in &self.descriptions {
            let body = d.encode_body();
            out.put_u32(d.kind());
            out.put_u32(body.len() as u32);
            out.extend_from_slice(&body);
        }
        out
    }

    /// Parse a 4.1 MODELDEF payload. Each entry's declared size must hold its
    /// body exactly; unknown kinds are kept as [`DataDescription::Other`].
    pub fn decode_payload(payload: &[u8], version: Version) -> Result<Self, NatNetError> {
        if !version.has_list_sizes() {
            return Err(NatNetError::Unsupported {
                list: "MODELDEF (needs 4.1 sizes)",
                version,
            });
        }
        let mut c = Cursor::new(payload);
        let n = c.count("modeldef.count", 8)?;
        let mut descriptions = Vec::with_capacity(n);
        for _ in 0..n {
            let kind = c.u32("description.kind")?;
            let size = c.u32("description.size")? as usize;
            let body = c.take(size, "description.body")?;
            descriptions.push(DataDescription::decode_body(kind, body)?);
        }
        c.finish("MODELDEF")?;
        Ok(ModelDef { descriptions })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_round_trip_and_size_check() {
        let packet = encode_message(msg::KEEPALIVE, &[]).unwrap();
        assert_eq!(packet, [10, 0, 0, 0]);
        assert_eq!(
            split_message(&[10, 0, 0, 0, 0]).unwrap(),
            (msg::KEEPALIVE, &[][..]),
            "SDK trailing NUL tolerated"
        );
        assert_eq!(
            split_message(&[7, 0, 9, 0, 1, 2]),
            Err(NatNetError::PayloadSize {
                declared: 9,
                actual: 2
            })
        );
        assert!(matches!(
            split_message(&[7]),
            Err(NatNetError::Truncated { .. })
        ));
    }

    #[test]
    fn connect_carries_the_requested_version() {
        let packet = encode_connect(Version::V4_1);
        let (id, payload) = split_message(&packet).unwrap();
        assert_eq!(
            (id, payload.len(), &payload[..4]),
            (msg::CONNECT, 270, &b"Ping"[..])
        );
        assert_eq!(connect_requested_version(payload), Some(Version::V4_1));
        assert_eq!(connect_requested_version(b"Ping\0"), None);
    }

    #[test]
    fn server_info_round_trips_with_and_without_the_clock_fields() {
        let mut info = ServerInfo {
            app_name: "psg emulator".into(),
            server_version: Version([3, 1, 0, 0]),
            natnet_version: Version::V4_1,
            high_res_clock_hz: Some(1_000_000),
            data_port: Some(1511),
            multicast: Some(false),
        };
        assert_eq!(
            ServerInfo::decode_payload(&info.encode_payload()),
            Ok(info.clone())
        );
        info.high_res_clock_hz = None;
        info.data_port = None;
        info.multicast = None;
        assert_eq!(info.encode_payload().len(), 264);
        assert_eq!(ServerInfo::decode_payload(&info.encode_payload()), Ok(info));
    }

    #[test]
    fn modeldef_round_trips_and_rejects_a_lying_size() {
        let def = ModelDef {
            descriptions: vec![
                DataDescription::MarkerSet {
                    name: "finger1".into(),
                    marker_names: vec!["a".into(), "b".into()],
                },
                DataDescription::RigidBody {
                    name: "holder".into(),
                    id: 7,
                    parent_id: -1,
                    offset: [0.0, 0.1, 0.2],
                    markers: vec![RigidBodyMarker {
                        offset: [1.0, 2.0, 3.0],
                        active_label: 0,
                        name: "h1".into(),
                    }],
                },
                DataDescription::Other {
                    kind: description_kind::CAMERA,
                    body: vec![1, 2, 3],
                },
            ],
        };
        let bytes = def.encode_payload();
        assert_eq!(ModelDef::decode_payload(&bytes, Version::V4_1), Ok(def));
        let mut lying = bytes.clone();
        lying[8] += 1; // first entry's size one byte too large: swallows the next entry's kind
        assert!(ModelDef::decode_payload(&lying, Version::V4_1).is_err());
    }
}
