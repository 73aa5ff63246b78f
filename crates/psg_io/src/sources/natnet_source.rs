//! [`NatNetSource`]: the OptiTrack motion capture as a sampler source, over
//! NatNet unicast UDP (never multicast).
//!
//! Handshake: CONNECT → SERVERINFO (gives the protocol version and the
//! clock of the frame stamps) → REQUEST_MODELDEF → MODELDEF; the server then
//! streams FRAMEOFDATA to this socket while KEEPALIVEs arrive. Each reading is
//! the labelled markers of the newest frame, in mm, in a fixed channel layout
//! (`models × markers_per_model`); an occluded or absent marker is NaN.
use std::net::SocketAddr;

use super::natnet::{
    encode_connect, encode_request, msg, split_message, ModelDef, NatNetError, ServerInfo, Version,
    COMMAND_PORT,
};
use super::natnet_frame::FrameOfData;
use super::udp_client::{Received, UdpClient};
use super::{sequence_into_stats, SourceUrl};
use crate::features::marker_channel;
use crate::sequence::SequenceCounter;
use crate::source::{flags, Reading, Source, SourceError, SourceStats};

/// The source's name: the column prefix.
const NAME: &str = "mocap";

/// Where the mocap is and which markers the readings carry.
#[derive(Clone, Debug)]
pub struct NatNetSourceConfig {
    /// The server's command address (Motive: port 1510).
    pub server: SocketAddr,
    /// Number of models (fingers); labelled marker model ids are 1..=models.
    pub models: u16,
    /// Markers per model; marker ids are 1..=markers_per_model.
    pub markers_per_model: u16,
    /// Send a KEEPALIVE this often (sampler ns).
    pub keepalive_every_ns: u64,
    /// Re-send CONNECT after this long without SERVERINFO, or without frames (sampler ns).
    pub reconnect_after_ns: u64,
    /// Report `Disconnected` after this long without a frame (sampler ns).
    pub silence_timeout_ns: u64,
    /// Stamp readings with the datagram's kernel arrival time (`now − age`)
    /// instead of the poll time. Off under a virtual clock.
    pub arrival_stamps: bool,
}

impl NatNetSourceConfig {
    /// The rig's layout: 3 fingers × 10 markers, keep-alive each 0.5 s, 1 s / 2 s timeouts.
    pub fn new(server: SocketAddr) -> Self {
        NatNetSourceConfig {
            server,
            models: 3,
            markers_per_model: 10,
            keepalive_every_ns: 500_000_000,
            reconnect_after_ns: 1_000_000_000,
            silence_timeout_ns: 2_000_000_000,
            arrival_stamps: true,
        }
    }

    /// From `natnet://HOST[:PORT][?models=N&markers=N]` (port 1510 by default).
    pub fn from_url(url: &str) -> Result<Self, SourceError> {
        let u = SourceUrl::parse(url, "natnet", COMMAND_PORT)?;
        u.only_keys(&["models", "markers"])?;
        let mut cfg = NatNetSourceConfig::new(u.addr);
        let count = |key: &str, default: u16| -> Result<u16, SourceError> {
            let v = u.number(key, f64::from(default))?;
            if v.fract() != 0.0 || v > 1000.0 {
                return Err(SourceError::BadUrl {
                    url: url.to_string(),
                    reason: format!("{key}={v} is not a count ≤ 1000"),
                });
            }
            Ok(v as u16)
        };
        cfg.models = count("models", cfg.models)?;
        cfg.markers_per_model = count("markers", cfg.markers_per_model)?;
        Ok(cfg)
    }

    /// Number of markers in a reading.
    pub fn marker_count(&self) -> usize {
        usize::from(self.models) * usize::from(self.markers_per_model)
    }
}

/// The motion capture over NatNet.
pub struct NatNetSource {
    cfg: NatNetSourceConfig,
    link: UdpClient,
    channels: Vec<String>,
    server_info: Option<ServerInfo>,
    model_def: Option<ModelDef>,
    frames: SequenceCounter,
    /// Receive buffer (a datagram can be up to 64 KiB).
    buf: Vec<u8>,
    latest: Option<Reading>,
    stats: SourceStats,
    last_error: Option<NatNetError>,
    last_keepalive_ns: Option<u64>,
    last_connect_ns: Option<u64>,
}

impl NatNetSource {
    /// Bind a client socket and send CONNECT.
    pub fn open(cfg: NatNetSourceConfig) -> Result<Self, SourceError> {
        let link = UdpClient::connect(cfg.server, NAME)?;
        let mut channels = Vec::with_capacity(3 * cfg.marker_count());
        for model in 1..=cfg.models {
            for marker in 1..=cfg.markers_per_model {
                for axis in ["x", "y", "z"] {
                    channels.push(marker_channel(
                        usize::from(model),
                        usize::from(marker),
                        axis,
                    ));
                }
            }
        }
        let mut source = NatNetSource {
            cfg,
            link,
            channels,
            server_info: None,
            model_def: None,
            frames: SequenceCounter::new(32),
            buf: vec![0u8; 65536],
            latest: None,
            stats: SourceStats::default(),
            last_error: None,
            last_keepalive_ns: None,
            last_connect_ns: None,
        };
        source.send(&encode_connect(Version::V4_1))?;
        Ok(source)
    }

    /// The server's SERVERINFO, once it answered.
    pub fn server_info(&self) -> Option<&ServerInfo> {
        self.server_info.as_ref()
    }

    /// The server's MODELDEF, once it answered.
    pub fn model_def(&self) -> Option<&ModelDef> {
        self.model_def.as_ref()
    }

    /// Wait until a datagram from the server is ready for `poll`, or `timeout`; `true` = ready.
    pub fn wait(&self, timeout: std::time::Duration) -> std::io::Result<bool> {
        self.link.wait(timeout)
    }

    /// Why the last rejected datagram was rejected.
    pub fn last_error(&self) -> Option<&NatNetError> {
        self.last_error.as_ref()
    }

    /// Tell the server to stop streaming to us.
    pub fn disconnect(&mut self) -> Result<(), SourceError> {
        self.send(&encode_request(msg::DISCONNECT))
    }

    fn version(&self) -> Version {
        self.server_info
            .as_ref()
            .map_or(Version::V4_1, |s| s.natnet_version)
    }

    fn send(&mut self, packet: &[u8]) -> Result<(), SourceError> {
        self.link.send(packet, &mut self.stats)
    }

    /// Take in every datagram that is waiting; `Ok(true)` = the server's port refused.
    fn drain(&mut self, buf: &mut [u8], now_ns: u64) -> std::io::Result<bool> {
        loop {
            match self.link.recv(buf)? {
                Received::Datagram { len, age_ns } => {
                    let arrived = match (self.cfg.arrival_stamps, age_ns) {
                        (true, Some(age)) => now_ns.saturating_sub(age),
                        _ => now_ns,
                    };
                    if let Err(e) = self.take_packet(&buf[..len], arrived) {
                        self.stats.malformed += 1;
                        self.last_error = Some(e);
                    }
                }
                Received::Drained => return Ok(false),
                Received::Refused => return Ok(true),
            }
        }
    }

    /// Decode one datagram; the error is counted by the caller.
    fn take_packet(&mut self, packet: &[u8], now_ns: u64) -> Result<(), NatNetError> {
        let (id, payload) = split_message(packet)?;
        match id {
            msg::SERVERINFO => {
                self.server_info = Some(ServerInfo::decode_payload(payload)?);
                // A failed send shows up as silence, and CONNECT is retried.
                let _ = self.send(&encode_request(msg::REQUEST_MODELDEF));
            }
            msg::MODELDEF => {
                self.model_def = Some(ModelDef::decode_payload(payload, self.version())?)
            }
            msg::FRAMEOFDATA => {
                let frame = FrameOfData::decode_payload(payload, self.version())?;
                self.take_frame(&frame, now_ns);
            }
            // Answers to commands we did not send, or server messages: accepted, nothing to do.
            msg::RESPONSE | msg::MESSAGESTRING | msg::UNRECOGNIZED_REQUEST => {}
            other => return Err(NatNetError::UnexpectedMessage(other)),
        }
        Ok(())
    }

    fn take_frame(&mut self, frame: &FrameOfData, now_ns: u64) {
        self.stats.packets += 1;
        let order = self.frames.observe(u64::from(frame.frame_number));
        sequence_into_stats(&self.frames, &mut self.stats);
        self.link.heard(now_ns);
        if !order.is_newest() {
            return; // a duplicate or late frame: older than the reading we hold
        }
        let per_model = usize::from(self.cfg.markers_per_model);
        let mut values = vec![f64::NAN; 3 * self.cfg.marker_count()];
        for m in &frame.labeled_markers {
            let (model, marker) = (usize::from(m.model_id()), usize::from(m.marker_id()));
            let in_layout = (1..=usize::from(self.cfg.models)).contains(&model)
                && (1..=per_model).contains(&marker);
            if !in_layout || m.occluded() {
                continue;
            }
            let k = 3 * ((model - 1) * per_model + (marker - 1));
            for axis in 0..3 {
                values[k + axis] = f64::from(m.position[axis]) * 1000.0; // NatNet streams metres
            }
        }
        let missing = values.iter().any(|v| v.is_nan());
        let clock_hz = self
            .server_info
            .as_ref()
            .and_then(|s| s.high_res_clock_hz)
            .filter(|hz| *hz > 0);
        let device_us = match clock_hz {
            // The mid-exposure stamp is the camera's own 64-bit clock: the best sample time.
            Some(hz) => Some(
                (u128::from(frame.suffix.stamp_camera_mid_exposure) * 1_000_000 / u128::from(hz))
                    as u64,
            ),
            None => Some((frame.suffix.timestamp.max(0.0) * 1e6).round() as u64),
        };
        self.latest = Some(Reading {
            host_ns: now_ns,
            device_us,
            values,
            flags: if missing { flags::MISSING } else { 0 },
        });
    }
}

impl Source for NatNetSource {
    fn name(&self) -> &str {
        NAME
    }

    fn channels(&self) -> &[String] {
        &self.channels
    }

    fn poll(&mut self, now_ns: u64) -> Result<(), SourceError> {
        // The buffer leaves `self` while `drain` borrows it, and always comes back.
        let mut buf = std::mem::take(&mut self.buf);
        let drained = self.drain(&mut buf, now_ns);
        self.buf = buf;
        let refused = drained?;
        let silence = self.link.silence_ns(now_ns);
        let last_connect = *self.last_connect_ns.get_or_insert(now_ns);
        if silence >= self.cfg.reconnect_after_ns
            && now_ns.saturating_sub(last_connect) >= self.cfg.reconnect_after_ns
        {
            // The server forgot us (restart, or we missed SERVERINFO): start over.
            self.last_connect_ns = Some(now_ns);
            self.server_info = None;
            self.frames.reset(); // a restarted server numbers its frames afresh
            let _ = self.send(&encode_connect(Version::V4_1));
        }
        if now_ns.saturating_sub(*self.last_keepalive_ns.get_or_insert(now_ns))
            >= self.cfg.keepalive_every_ns
        {
            self.last_keepalive_ns = Some(now_ns);
            let _ = self.send(&encode_request(msg::KEEPALIVE));
        }
        if refused || silence >= self.cfg.silence_timeout_ns {
            return Err(self.link.disconnected(&mut self.stats));
        }
        Ok(())
    }

    fn latest(&self) -> Option<&Reading> {
        self.latest.as_ref()
    }

    fn stats(&self) -> SourceStats {
        self.stats.clone()
    }
}
