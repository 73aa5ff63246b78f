//! The emulated ATI Axia80 on RDT/UDP (docs/hardware.md §4): requests 0x0000 stop,
//! 0x0002 real-time, 0x0003 buffered, 0x0042 bias; 36-byte big-endian records
//! with `rdt_sequence` (1 at each request), `ft_sequence` (ADC samples since
//! boot) and status bit 30 on overload. One client: the latest requester wins.
//!
//! The wire format is `psg_io::sources::rdt` (the host decodes with the same
//! crate, and the golden vectors in `crates/psg_io/tests/data` pin both).
use std::io;
use std::net::{SocketAddr, UdpSocket};

use psg_io::sources::rdt::{
    RdtCommand, RdtError, RdtRecord, RdtRequest, RdtScale, DEFAULT_ADC_RATE_HZ, RDT_PORT,
    STATUS_OVERLOAD,
};
use serde::{Deserialize, Serialize};

use super::packet_loss::{PacketLoss, PacketLossConfig};
use super::udp_server::{UdpDevice, UdpServer};
use crate::plant::{RigSnapshot, SharedSnapshot};

/// Settings of the emulated sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RdtServerConfig {
    /// UDP port on 127.0.0.1; 0 picks a free one (the sensor's own is 49152).
    pub port: u16,
    /// Records per second while streaming (real sensors: up to the ADC rate).
    pub rate_hz: f64,
    /// The ADC rate that `ft_sequence` counts at.
    pub adc_rate_hz: f64,
    /// Counts per newton (the sensor's calcpf).
    pub counts_per_force: f64,
    /// Counts per newton-metre (calcpt).
    pub counts_per_torque: f64,
    /// Records per datagram in buffered mode (command 0x0003).
    pub buffered_records: usize,
    /// `true`: a thread streams at `rate_hz`; `false`: only [`RdtServer::emit_for`] emits (virtual time).
    pub paced: bool,
    /// Dropped record datagrams (each drop still consumes an `rdt_sequence`).
    pub loss: PacketLossConfig,
}

impl Default for RdtServerConfig {
    fn default() -> Self {
        let scale = RdtScale::default();
        RdtServerConfig {
            port: RDT_PORT,
            rate_hz: 100.0,
            adc_rate_hz: DEFAULT_ADC_RATE_HZ,
            counts_per_force: scale.counts_per_force,
            counts_per_torque: scale.counts_per_torque,
            buffered_records: 10,
            paced: true,
            loss: PacketLossConfig::default(),
        }
    }
}

/// Counters of the emulated sensor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RdtServerStats {
    /// Valid requests received.
    pub requests: u64,
    /// Requests rejected (length, header or command).
    pub bad_requests: u64,
    /// Records produced (sent or dropped).
    pub records: u64,
    /// Datagrams sent.
    pub datagrams_sent: u64,
    /// Datagrams dropped by the loss injection.
    pub datagrams_dropped: u64,
}

#[derive(Clone, Copy, Debug)]
struct Stream {
    client: SocketAddr,
    buffered: bool,
    /// Records still to send; `None` = until stopped.
    remaining: Option<u32>,
}

/// The sensor's protocol state: who streams, sequence, bias.
pub struct RdtDevice {
    cfg: RdtServerConfig,
    scale: RdtScale,
    snapshot: SharedSnapshot,
    stream: Option<Stream>,
    rdt_sequence: u32,
    bias: [i32; 6],
    pending: Vec<u8>,
    loss: PacketLoss,
    stats: RdtServerStats,
    last_error: Option<RdtError>,
}

impl RdtDevice {
    fn new(cfg: RdtServerConfig, snapshot: SharedSnapshot) -> io::Result<Self> {
        let invalid = |m: String| io::Error::new(io::ErrorKind::InvalidInput, m);
        for (name, v) in [
            ("counts_per_force", cfg.counts_per_force),
            ("counts_per_torque", cfg.counts_per_torque),
            ("adc_rate_hz", cfg.adc_rate_hz),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!("rdt.{name} = {v} must be positive")));
            }
        }
        if cfg.buffered_records == 0
            || cfg.buffered_records * psg_io::sources::rdt::RECORD_LEN > 1400
        {
            return Err(invalid(format!(
                "rdt.buffered_records = {} must be 1..=38 (one datagram)",
                cfg.buffered_records
            )));
        }
        let loss = PacketLoss::new(cfg.loss).map_err(invalid)?;
        let scale = RdtScale {
            counts_per_force: cfg.counts_per_force,
            counts_per_torque: cfg.counts_per_torque,
        };
        Ok(RdtDevice {
            cfg,
            scale,
            snapshot,
            stream: None,
            rdt_sequence: 0,
            bias: [0; 6],
            pending: Vec::new(),
            loss,
            stats: RdtServerStats::default(),
            last_error: None,
        })
    }

    /// Why the last bad request was rejected.
    pub fn last_error(&self) -> Option<RdtError> {
        self.last_error
    }

    fn raw_counts(&self, snap: &RigSnapshot) -> [i32; 6] {
        self.scale.to_counts(&snap.force_n, &snap.torque_nm)
    }

    /// The record the sensor reports for `snap` (bias applied, sequence advanced).
    pub fn record_for(&mut self, snap: &RigSnapshot) -> RdtRecord {
        let raw = self.raw_counts(snap);
        let mut counts = [0i32; 6];
        for i in 0..6 {
            counts[i] = raw[i].saturating_sub(self.bias[i]);
        }
        self.rdt_sequence = self.rdt_sequence.wrapping_add(1);
        self.stats.records += 1;
        RdtRecord {
            rdt_sequence: self.rdt_sequence,
            // Truncation to u32 is the counter's wrap.
            ft_sequence: (snap.t_s.max(0.0) * self.cfg.adc_rate_hz).round() as u64 as u32,
            status: if snap.overload { STATUS_OVERLOAD } else { 0 },
            counts,
        }
    }

    fn handle(&mut self, from: SocketAddr, bytes: &[u8]) -> Result<(), RdtError> {
        let req = RdtRequest::decode(bytes)?;
        self.stats.requests += 1;
        match req.command {
            RdtCommand::RealTime | RdtCommand::Buffered => {
                // The latest requester wins; its sequence restarts at 1.
                let remaining = (req.sample_count != 0).then_some(req.sample_count);
                self.stream = Some(Stream {
                    client: from,
                    buffered: req.command == RdtCommand::Buffered,
                    remaining,
                });
                self.rdt_sequence = 0;
                self.pending.clear();
            }
            RdtCommand::Stop => self.stream = None,
            RdtCommand::Bias => {
                let snap = self
                    .snapshot
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .clone();
                self.bias = self.raw_counts(&snap);
            }
            RdtCommand::ResetThresholdLatch => {}
        }
        Ok(())
    }

    fn send(&mut self, socket: &UdpSocket, to: SocketAddr) {
        let packet = std::mem::take(&mut self.pending);
        if self.loss.drop_next() {
            self.stats.datagrams_dropped += 1;
        } else if socket.send_to(&packet, to).is_ok() {
            self.stats.datagrams_sent += 1;
        }
    }
}

impl UdpDevice for RdtDevice {
    type Stats = RdtServerStats;

    fn stats(&self) -> RdtServerStats {
        self.stats
    }

    fn client(&self) -> Option<SocketAddr> {
        self.stream.map(|s| s.client)
    }

    fn on_datagram(&mut self, _socket: &UdpSocket, from: SocketAddr, bytes: &[u8], _now_s: f64) {
        if let Err(e) = self.handle(from, bytes) {
            self.stats.bad_requests += 1;
            self.last_error = Some(e);
        }
    }

    fn on_tick(&mut self, socket: &UdpSocket, snapshot: &RigSnapshot, _now_s: f64) {
        let Some(mut stream) = self.stream else {
            return;
        };
        let record = self.record_for(snapshot);
        self.pending.extend_from_slice(&record.encode());
        let per_packet = if stream.buffered {
            self.cfg.buffered_records
        } else {
            1
        };
        let done = match stream.remaining.as_mut() {
            Some(n) => {
                *n -= 1;
                *n == 0
            }
            None => false,
        };
        if done || self.pending.len() >= per_packet * psg_io::sources::rdt::RECORD_LEN {
            self.send(socket, stream.client);
        }
        self.stream = if done { None } else { Some(stream) };
    }
}

/// The running emulated sensor; `emit_for` streams one record in virtual time.
pub type RdtServer = UdpServer<RdtDevice>;

impl RdtServer {
    /// Bind 127.0.0.1:`cfg.port` and serve the load cell of `snapshot`.
    pub fn start(cfg: RdtServerConfig, snapshot: SharedSnapshot) -> io::Result<Self> {
        let rate = cfg.paced.then_some(cfg.rate_hz);
        let device = RdtDevice::new(cfg.clone(), snapshot.clone())?;
        UdpServer::bind(cfg.port, rate, device, snapshot, "rdt-server")
    }
}
