//! The emulated OptiTrack Motive on NatNet 4.1, unicast UDP on 127.0.0.1 only
//! (docs/hardware.md §5; never multicast). CONNECT → SERVERINFO, REQUEST_MODELDEF
//! → MODELDEF, REQUEST_FRAMEOFDATA → one frame; FRAMEOFDATA at `rate_hz` to the
//! latest connected client while its KEEPALIVEs (or any message) keep coming.
//!
//! Each finger is a marker set `finger{i}` (markers `finger{i}_{j}`); the 30
//! labelled markers have id `i << 16 | j` (1-based). Positions stream in
//! metres, as Motive does; an occluded marker is flagged `OCCLUDED` and reads
//! 0 in its marker set. Packet layout: `psg_io::sources::natnet{,_frame}`.
use std::io;
use std::net::{SocketAddr, UdpSocket};

use psg_io::sources::natnet::{
    encode_message, msg, split_message, DataDescription, ModelDef, NatNetError, ServerInfo,
    Version, COMMAND_PORT,
};
use psg_io::sources::natnet_frame::{
    marker_params, FrameOfData, FrameSuffix, LabeledMarker, MarkerSetData,
};
use serde::{Deserialize, Serialize};

use super::packet_loss::{PacketLoss, PacketLossConfig};
use super::udp_server::{UdpDevice, UdpServer};
use crate::plant::{RigSnapshot, SharedSnapshot};

/// Ticks per second of the frame suffix's high-resolution stamps (µs).
pub const CLOCK_HZ: u64 = 1_000_000;

/// Settings of the emulated Motive.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NatNetServerConfig {
    /// UDP command port on 127.0.0.1; 0 picks a free one (Motive's is 1510).
    pub port: u16,
    /// Frames per second while a client is connected.
    pub rate_hz: f64,
    /// Markers per finger; the snapshot's markers are split into fingers of this size.
    pub markers_per_finger: usize,
    /// Stop streaming to a client not heard from for this long, s.
    pub keepalive_timeout_s: f64,
    /// Marker diameter reported in frames, m.
    pub marker_size_m: f32,
    /// `true`: a thread streams at `rate_hz`; `false`: only [`NatNetServer::emit_for`] emits (virtual time).
    pub paced: bool,
    /// Dropped FRAMEOFDATA datagrams (each drop still consumes a frame number).
    pub loss: PacketLossConfig,
}

impl Default for NatNetServerConfig {
    fn default() -> Self {
        NatNetServerConfig {
            port: COMMAND_PORT,
            rate_hz: 120.0,
            markers_per_finger: 10,
            keepalive_timeout_s: 5.0,
            marker_size_m: 0.004,
            paced: true,
            loss: PacketLossConfig::default(),
        }
    }
}

/// Counters of the emulated Motive.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NatNetServerStats {
    /// CONNECT requests answered.
    pub connects: u64,
    /// Valid client messages of any kind.
    pub requests: u64,
    /// Client datagrams that did not parse or have an unknown id.
    pub bad_requests: u64,
    /// Frames produced (sent or dropped).
    pub frames: u64,
    /// Frame datagrams sent.
    pub frames_sent: u64,
    /// Frame datagrams dropped by the loss injection.
    pub frames_dropped: u64,
}

/// Motive's protocol state: the client, its last sign of life, the frame counter.
pub struct NatNetDevice {
    cfg: NatNetServerConfig,
    snapshot: SharedSnapshot,
    client: Option<SocketAddr>,
    last_heard_s: f64,
    frame_number: u32,
    fingers: usize,
    loss: PacketLoss,
    stats: NatNetServerStats,
    last_error: Option<NatNetError>,
}

impl NatNetDevice {
    fn new(cfg: NatNetServerConfig, snapshot: SharedSnapshot, fingers: usize) -> io::Result<Self> {
        let invalid = |m: String| io::Error::new(io::ErrorKind::InvalidInput, m);
        if cfg.markers_per_finger == 0
            || cfg.markers_per_finger > 0xFFFF
            || cfg.keepalive_timeout_s.is_nan()
            || cfg.keepalive_timeout_s <= 0.0
        {
            return Err(invalid(
                "natnet.markers_per_finger must be 1..=65535 and keepalive_timeout_s positive"
                    .into(),
            ));
        }
        let loss = PacketLoss::new(cfg.loss).map_err(invalid)?;
        Ok(NatNetDevice {
            cfg,
            snapshot,
            client: None,
            last_heard_s: 0.0,
            frame_number: 0,
            fingers: fingers.max(1),
            loss,
            stats: NatNetServerStats::default(),
            last_error: None,
        })
    }

    /// What SERVERINFO says.
    pub fn server_info(&self) -> ServerInfo {
        ServerInfo {
            app_name: "psg firmware_sim (Motive emulator)".into(),
            server_version: Version([3, 1, 0, 0]),
            natnet_version: Version::V4_1,
            high_res_clock_hz: Some(CLOCK_HZ),
            data_port: Some(0),
            multicast: Some(false),
        }
    }

    /// What MODELDEF says: one marker set per finger.
    pub fn model_def(&self) -> ModelDef {
        let descriptions = (1..=self.fingers)
            .map(|i| DataDescription::MarkerSet {
                name: format!("finger{i}"),
                marker_names: (1..=self.cfg.markers_per_finger)
                    .map(|j| format!("finger{i}_{j}"))
                    .collect(),
            })
            .collect();
        ModelDef { descriptions }
    }

    /// The frame Motive streams for `snap` (advances the frame number).
    pub fn frame_for(&mut self, snap: &RigSnapshot) -> FrameOfData {
        self.frame_number = self.frame_number.wrapping_add(1);
        self.stats.frames += 1;
        let per = self.cfg.markers_per_finger;
        let mut marker_sets: Vec<MarkerSetData> = (1..=self.fingers)
            .map(|i| MarkerSetData {
                name: format!("finger{i}"),
                positions: Vec::with_capacity(per),
            })
            .collect();
        let mut labeled_markers = Vec::with_capacity(snap.markers_mm.len());
        for (k, p) in snap.markers_mm.iter().enumerate().take(self.fingers * per) {
            let (finger, j) = (k / per, k % per);
            let visible = snap.marker_visible.get(k).copied().unwrap_or(true);
            let metres = if visible {
                p.map(|v| (v / 1000.0) as f32)
            } else {
                [0.0; 3]
            };
            marker_sets[finger].positions.push(metres);
            labeled_markers.push(LabeledMarker {
                id: ((finger as u32 + 1) << 16) | (j as u32 + 1),
                position: metres,
                size: self.cfg.marker_size_m,
                params: marker_params::HAS_MODEL
                    | if visible {
                        marker_params::POINT_CLOUD_SOLVED
                    } else {
                        marker_params::OCCLUDED
                    },
                residual: if visible { 0.0002 } else { 0.0 },
            });
        }
        let stamp = (snap.t_s.max(0.0) * CLOCK_HZ as f64).round() as u64;
        FrameOfData {
            frame_number: self.frame_number,
            marker_sets,
            unlabeled_markers: Vec::new(),
            rigid_bodies: Vec::new(),
            labeled_markers,
            suffix: FrameSuffix {
                timestamp: snap.t_s,
                stamp_camera_mid_exposure: stamp,
                // A plausible pipeline: 2 ms to the PC, 1 ms to the wire.
                stamp_data_received: stamp + 2_000,
                stamp_transmit: stamp + 3_000,
                ..FrameSuffix::default()
            },
        }
    }

    fn reply(&self, socket: &UdpSocket, to: SocketAddr, id: u16, payload: &[u8]) {
        if let Ok(packet) = encode_message(id, payload) {
            let _ = socket.send_to(&packet, to);
        }
    }

    fn handle(
        &mut self,
        socket: &UdpSocket,
        from: SocketAddr,
        bytes: &[u8],
        now_s: f64,
    ) -> Result<(), NatNetError> {
        let (id, _payload) = split_message(bytes)?;
        match id {
            msg::CONNECT => {
                // Whatever version CONNECT asks for, this server speaks 4.1 (the client follows SERVERINFO).
                self.client = Some(from);
                self.stats.connects += 1;
                self.reply(
                    socket,
                    from,
                    msg::SERVERINFO,
                    &self.server_info().encode_payload(),
                );
            }
            msg::REQUEST_MODELDEF => self.reply(
                socket,
                from,
                msg::MODELDEF,
                &self.model_def().encode_payload(),
            ),
            msg::REQUEST_FRAMEOFDATA => {
                let snap = self
                    .snapshot
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .clone();
                let frame = self.frame_for(&snap);
                self.reply(socket, from, msg::FRAMEOFDATA, &frame.encode_payload());
            }
            msg::KEEPALIVE => {}
            msg::DISCONNECT if self.client == Some(from) => self.client = None,
            msg::DISCONNECT => {}
            msg::REQUEST => self.reply(socket, from, msg::UNRECOGNIZED_REQUEST, &[]),
            other => return Err(NatNetError::UnexpectedMessage(other)),
        }
        if self.client == Some(from) {
            self.last_heard_s = now_s;
        }
        self.stats.requests += 1;
        Ok(())
    }
}

impl UdpDevice for NatNetDevice {
    type Stats = NatNetServerStats;

    fn stats(&self) -> NatNetServerStats {
        self.stats
    }

    fn client(&self) -> Option<SocketAddr> {
        self.client
    }

    fn on_datagram(&mut self, socket: &UdpSocket, from: SocketAddr, bytes: &[u8], now_s: f64) {
        if let Err(e) = self.handle(socket, from, bytes, now_s) {
            self.stats.bad_requests += 1;
            self.last_error = Some(e);
        }
    }

    fn on_tick(&mut self, socket: &UdpSocket, snapshot: &RigSnapshot, now_s: f64) {
        let Some(client) = self.client else { return };
        if now_s - self.last_heard_s > self.cfg.keepalive_timeout_s {
            self.client = None; // the client went away without DISCONNECT
            return;
        }
        let frame = self.frame_for(snapshot);
        if self.loss.drop_next() {
            self.stats.frames_dropped += 1;
            return;
        }
        if let Ok(packet) = encode_message(msg::FRAMEOFDATA, &frame.encode_payload()) {
            if socket.send_to(&packet, client).is_ok() {
                self.stats.frames_sent += 1;
            }
        }
    }
}

/// The running emulated Motive; `emit_for` streams one frame in virtual time.
pub type NatNetServer = UdpServer<NatNetDevice>;

impl NatNetServer {
    /// Bind 127.0.0.1:`cfg.port` and serve the markers of `snapshot` (its
    /// marker count at start, divided by `markers_per_finger`, is the finger count).
    pub fn start(cfg: NatNetServerConfig, snapshot: SharedSnapshot) -> io::Result<Self> {
        let markers = snapshot
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .markers_mm
            .len();
        let fingers = if markers == 0 {
            3
        } else {
            markers.div_ceil(cfg.markers_per_finger.max(1))
        };
        let rate = cfg.paced.then_some(cfg.rate_hz);
        let device = NatNetDevice::new(cfg.clone(), snapshot.clone(), fingers)?;
        UdpServer::bind(cfg.port, rate, device, snapshot, "natnet-server")
    }
}
