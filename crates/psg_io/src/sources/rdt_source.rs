//! [`RdtSource`]: the Axia80 load cell as a sampler source, over RDT/UDP.
//!
//! On open it sends the real-time request (command 0x0002, count 0 = stream
//! until stopped); each `poll` drains the socket, decodes every record and
//! keeps the newest. Lost packets show up as `rdt_sequence` gaps in
//! `stats().gaps`; a datagram that is not whole records is `malformed`. If
//! the stream falls silent the request is re-sent (the sensor keeps only the
//! latest requester, so another client may have taken it over).
use std::net::SocketAddr;

use super::rdt::{
    decode_records, RdtCommand, RdtError, RdtRecord, RdtRequest, RdtScale, DEFAULT_ADC_RATE_HZ,
    RDT_PORT,
};
use super::udp_client::{Received, UdpClient};
use super::{sequence_into_stats, SourceUrl, Unwrap32};
use crate::loadcell::status_flags;
use crate::sequence::SequenceCounter;
use crate::source::{Reading, Source, SourceError, SourceStats};

pub use crate::loadcell::FLAG_STATUS_ERROR;

/// The source's name: the column prefix.
const NAME: &str = "loadcell";

pub use crate::loadcell::CHANNELS;

/// How to reach and scale one sensor.
#[derive(Clone, Debug)]
pub struct RdtSourceConfig {
    /// The sensor (or emulator) RDT address.
    pub server: SocketAddr,
    /// Counts per N and per N·m of this sensor's calibration.
    pub scale: RdtScale,
    /// The sensor's ADC rate: `ft_sequence` ticks at it, giving `Reading::device_us`.
    pub adc_rate_hz: f64,
    /// Re-send the streaming request after this long without a record (sampler ns).
    pub rerequest_after_ns: u64,
    /// Report `Disconnected` after this long without a record (sampler ns).
    pub silence_timeout_ns: u64,
    /// Stamp readings with the datagram's kernel arrival time (`now − age`)
    /// instead of the poll time. Off under a virtual clock, where wall-clock
    /// ages mean nothing.
    pub arrival_stamps: bool,
}

impl RdtSourceConfig {
    /// Defaults for `server`: the manual's 1e6 counts per unit, 7912 Hz, 0.5 s / 2 s timeouts.
    pub fn new(server: SocketAddr) -> Self {
        RdtSourceConfig {
            server,
            scale: RdtScale::default(),
            adc_rate_hz: DEFAULT_ADC_RATE_HZ,
            rerequest_after_ns: 500_000_000,
            silence_timeout_ns: 2_000_000_000,
            arrival_stamps: true,
        }
    }

    /// From `rdt://HOST[:PORT][?cpf=N&cpt=N&adc_hz=N]` (port 49152 by default).
    pub fn from_url(url: &str) -> Result<Self, SourceError> {
        let u = SourceUrl::parse(url, "rdt", RDT_PORT)?;
        u.only_keys(&["cpf", "cpt", "adc_hz"])?;
        let mut cfg = RdtSourceConfig::new(u.addr);
        cfg.scale.counts_per_force = u.number("cpf", cfg.scale.counts_per_force)?;
        cfg.scale.counts_per_torque = u.number("cpt", cfg.scale.counts_per_torque)?;
        cfg.adc_rate_hz = u.number("adc_hz", cfg.adc_rate_hz)?;
        Ok(cfg)
    }
}

/// The load cell over RDT.
pub struct RdtSource {
    cfg: RdtSourceConfig,
    link: UdpClient,
    channels: Vec<String>,
    sequence: SequenceCounter,
    ft_clock: Unwrap32,
    latest: Option<Reading>,
    stats: SourceStats,
    last_error: Option<RdtError>,
    last_request_ns: Option<u64>,
}

impl RdtSource {
    /// Bind a client socket and send the streaming request.
    pub fn open(cfg: RdtSourceConfig) -> Result<Self, SourceError> {
        let link = UdpClient::connect(cfg.server, NAME)?;
        let mut source = RdtSource {
            cfg,
            link,
            channels: CHANNELS.iter().map(|c| c.to_string()).collect(),
            sequence: SequenceCounter::new(32),
            ft_clock: Unwrap32::default(),
            latest: None,
            stats: SourceStats::default(),
            last_error: None,
            last_request_ns: None,
        };
        source.send(RdtCommand::RealTime)?;
        Ok(source)
    }

    /// The address this client receives on.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.link.local_addr()
    }

    /// Zero the sensor at its current load (software bias, command 0x0042).
    pub fn bias(&mut self) -> Result<(), SourceError> {
        self.send(RdtCommand::Bias)?;
        self.stats.tares += 1;
        Ok(())
    }

    /// Ask the sensor to stop streaming (command 0x0000).
    pub fn stop(&mut self) -> Result<(), SourceError> {
        self.send(RdtCommand::Stop)
    }

    /// Wait until a datagram from the sensor is ready for `poll`, or `timeout`; `true` = ready.
    pub fn wait(&self, timeout: std::time::Duration) -> std::io::Result<bool> {
        self.link.wait(timeout)
    }

    /// Why the last rejected datagram was rejected.
    pub fn last_error(&self) -> Option<RdtError> {
        self.last_error
    }

    fn send(&mut self, command: RdtCommand) -> Result<(), SourceError> {
        if command == RdtCommand::RealTime {
            self.sequence.reset(); // the sensor restarts rdt_sequence at 1
        }
        let request = RdtRequest {
            command,
            sample_count: 0,
        };
        self.link.send(&request.encode(), &mut self.stats)
    }

    /// Take one record that arrived at `now_ns` (sampler clock).
    fn take_record(&mut self, record: &RdtRecord, now_ns: u64) {
        self.stats.packets += 1;
        let order = self.sequence.observe(u64::from(record.rdt_sequence));
        sequence_into_stats(&self.sequence, &mut self.stats);
        if !order.is_newest() {
            return; // a duplicate or late record: older than the reading we hold
        }
        let ticks = self.ft_clock.extend(record.ft_sequence);
        let reading_flags = status_flags(record.status, super::rdt::STATUS_OVERLOAD);
        self.latest = Some(Reading {
            host_ns: now_ns,
            device_us: Some((ticks as f64 * 1e6 / self.cfg.adc_rate_hz).round() as u64),
            values: self.cfg.scale.to_wrench(&record.counts).to_vec(),
            flags: reading_flags,
        });
    }
}

impl Source for RdtSource {
    fn name(&self) -> &str {
        NAME
    }

    fn channels(&self) -> &[String] {
        &self.channels
    }

    fn poll(&mut self, now_ns: u64) -> Result<(), SourceError> {
        let mut buf = [0u8; 2048];
        let refused = loop {
            match self.link.recv(&mut buf)? {
                Received::Datagram { len, age_ns } => match decode_records(&buf[..len]) {
                    Ok(records) => {
                        let arrived = match (self.cfg.arrival_stamps, age_ns) {
                            (true, Some(age)) => now_ns.saturating_sub(age),
                            _ => now_ns,
                        };
                        records.iter().for_each(|r| self.take_record(r, arrived));
                        self.link.heard(now_ns);
                    }
                    Err(e) => {
                        self.stats.malformed += 1;
                        self.last_error = Some(e);
                    }
                },
                Received::Drained => break false,
                Received::Refused => break true,
            }
        };
        let silence = self.link.silence_ns(now_ns);
        let since_request = now_ns.saturating_sub(*self.last_request_ns.get_or_insert(now_ns));
        if silence >= self.cfg.rerequest_after_ns && since_request >= self.cfg.rerequest_after_ns {
            self.last_request_ns = Some(now_ns);
            // A failed re-request is reported below as the silence it causes.
            let _ = self.send(RdtCommand::RealTime);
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

    fn tare(&mut self) -> Result<bool, SourceError> {
        self.bias().map(|()| true)
    }
}
