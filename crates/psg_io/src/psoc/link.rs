//! The session itself: commands out, frames in, reconnects, and the
//! sample stream as a [`Source`].
use std::collections::VecDeque;
use std::time::Duration;

use crate::clock::Clock;
use crate::codec::{DecodeEvent, DecoderStats, StreamDecoder};
use crate::protocol::{Duties, FaultCode, Frame, Info, Message, MsgType, RawSample};
use crate::sensors::{Calibration, SensorModel};
use crate::source::{flags, Reading, Source, SourceError, SourceStats};
use crate::transport::{self, Transport, TransportError};
use crate::unwrap::Unwrap32;

use super::arrival::ArrivalEstimator;
use super::config::PsocConfig;
use super::counters::{LinkCounters, LinkEvent};
use super::duties::validate_duties;
use super::error::{NotSettled, PsocError};
use super::handshake::Handshake;
use super::reading::{channel_names, to_reading};
use super::reference::{AtmosphericReference, Settler};

/// How a lost transport is opened again.
pub type Reopen = Box<dyn FnMut() -> Result<Box<dyn Transport>, TransportError> + Send>;

/// Largest events backlog kept for the user (oldest dropped first).
const MAX_EVENTS: usize = 256;
/// A command not acknowledged within this is counted as unacked.
const ACK_TIMEOUT_NS: u64 = 1_000_000_000;
/// Heartbeat period while `start_stream` waits for still pressure (the
/// protocol asks for a frame at least every 200 ms).
const SETTLE_HEARTBEAT_NS: u64 = 100_000_000;
/// Largest per-poll read budget, so one poll cannot starve the sampler.
const MAX_POLL_BYTES: usize = 64 * 1024;

/// The device session.
pub struct PsocLink {
    port: String,
    transport: Option<Box<dyn Transport>>,
    reopen: Option<Reopen>,
    config: PsocConfig,
    decoder: StreamDecoder,
    tx_seq: u16,
    model: SensorModel,
    n: usize,
    max_duty: Vec<f64>,
    commanded: Vec<f64>,
    stream_rate: Option<u16>,
    channels: Vec<String>,
    latest: Option<Reading>,
    /// Set by a FAULT frame, folded into the next reading's flags.
    fault_pending: bool,
    events: VecDeque<LinkEvent>,
    counters: LinkCounters,
    awaiting_ack: VecDeque<(u16, MsgType, u64)>,
    clock_sync: ArrivalEstimator,
    device_time: Unwrap32,
    last_sent_ns: u64,
    last_reconnect_try_ns: Option<u64>,
    /// INFO re-requested after a reconnect and not answered yet.
    awaiting_info: bool,
    /// Waiting for still vented pressure to (re-)take the reference.
    settling: Option<Settler>,
    /// The last reference taken from the stream (None: configured or not yet).
    reference: Option<AtmosphericReference>,
    /// Set when the board after a reconnect reported another INFO: what differs.
    board_changed: Option<String>,
}

impl PsocLink {
    /// Open `port` (a tty path or `socket://host:port`) and handshake.
    pub fn open(port: &str, config: PsocConfig, clock: &dyn Clock) -> Result<PsocLink, PsocError> {
        let transport = transport::open(port)?;
        let url = port.to_string();
        let reopen: Reopen = Box::new(move || transport::open(&url));
        PsocLink::with_transport(transport, Some(reopen), config, clock)
    }

    /// Handshake over an already open transport (in-memory pair, emulator).
    /// `reopen`, when given, is how a lost link is opened again.
    pub fn with_transport(
        transport: Box<dyn Transport>,
        reopen: Option<Reopen>,
        config: PsocConfig,
        clock: &dyn Clock,
    ) -> Result<PsocLink, PsocError> {
        let port = transport.describe();
        let mut session = Handshake {
            port: port.clone(),
            transport,
            decoder: StreamDecoder::new(),
            tx_seq: 0,
        };
        let info = session.get_info(clock, config.handshake_timeout)?;
        let n = usize::from(info.n_channels);
        let mut calibration = config
            .calibration
            .clone()
            .unwrap_or_else(|| Calibration::default_gripper(n));
        if let Some(limit) = config.max_pressure_kpa {
            calibration.max_pressure_kpa = limit;
        }
        calibration.validate()?;
        let model = SensorModel::new(calibration, info)?;
        let max_duty = (0..n).map(|c| model.max_safe_duty(c)).collect();
        Ok(PsocLink {
            port,
            transport: Some(session.transport),
            reopen,
            config,
            decoder: session.decoder,
            tx_seq: session.tx_seq,
            model,
            n,
            max_duty,
            commanded: vec![0.0; n],
            stream_rate: None,
            channels: channel_names(n),
            latest: None,
            fault_pending: false,
            events: VecDeque::new(),
            counters: LinkCounters::default(),
            awaiting_ack: VecDeque::new(),
            clock_sync: ArrivalEstimator::default(),
            device_time: Unwrap32::default(),
            last_sent_ns: 0,
            last_reconnect_try_ns: None,
            awaiting_info: false,
            settling: None,
            reference: None,
            board_changed: None,
        })
    }

    pub fn port(&self) -> &str {
        &self.port
    }
    pub fn config(&self) -> &PsocConfig {
        &self.config
    }
    pub fn info(&self) -> &Info {
        self.model.info()
    }
    pub fn model(&self) -> &SensorModel {
        &self.model
    }
    pub fn n_channels(&self) -> usize {
        self.n
    }
    /// The per-channel duty limit that commands are clamped to.
    pub fn max_duty(&self) -> &[f64] {
        &self.max_duty
    }
    /// The duties last sent (after clamping).
    pub fn commanded(&self) -> &[f64] {
        &self.commanded
    }
    pub fn is_connected(&self) -> bool {
        self.transport.is_some()
    }
    pub fn counters(&self) -> &LinkCounters {
        &self.counters
    }
    pub fn decoder_stats(&self) -> DecoderStats {
        self.decoder.stats()
    }
    /// Take the events reported since the last call.
    pub fn drain_events(&mut self) -> Vec<LinkEvent> {
        self.events.drain(..).collect()
    }
    /// The atmospheric reference last taken from still vented pressure (None
    /// when the calibration configures it, or before `start_stream`).
    pub fn reference(&self) -> Option<&AtmosphericReference> {
        self.reference.as_ref()
    }
    /// What differs when the board after a reconnect reported another INFO.
    pub fn board_changed(&self) -> Option<&str> {
        self.board_changed.as_deref()
    }
    /// Host monotonic ns of the last frame we sent (for heartbeat pacing).
    pub fn last_sent_ns(&self) -> u64 {
        self.last_sent_ns
    }

    /// VENT, START(rate) and, unless the calibration configures it, capture
    /// the atmospheric reference from the first vented samples.
    pub fn start_stream(&mut self, rate_hz: u16, clock: &dyn Clock) -> Result<(), PsocError> {
        let max = self.info().max_rate_hz;
        if rate_hz == 0 || rate_hz > max {
            return Err(PsocError::Protocol {
                port: self.port.clone(),
                detail: format!(
                    "stream rate {rate_hz} Hz is outside 1..={max} Hz that the board accepts"
                ),
            });
        }
        let now = clock.now_ns();
        self.vent(now)?;
        self.send(Message::Start { rate_hz }, now)?;
        self.stream_rate = Some(rate_hz);
        self.begin_settling(now);
        while self.settling.is_some() {
            let t = clock.now_ns();
            // The wait lasts longer than the board's watchdog (500 ms): feed it.
            if t.saturating_sub(self.last_sent_ns) >= SETTLE_HEARTBEAT_NS {
                self.heartbeat(t)?;
            }
            self.poll_inner(t, wait_slice(clock))?;
            if clock.is_virtual() && self.settling.is_some() {
                clock.sleep_until(t + 1_000_000);
            }
        }
        Ok(())
    }

    /// Wait for still vented pressure (unless the calibration configures the
    /// reference): samples are taken in by `take_sample`, the timeout is
    /// checked by `poll_inner`.
    fn begin_settling(&mut self, now_ns: u64) {
        if self.model.calibration().atmospheric_kpa.is_some() {
            return;
        }
        self.settling = Some(Settler::new(
            self.n,
            self.config.atmosphere_still_kpa,
            self.config.atmosphere_still.as_micros() as u64,
            now_ns,
        ));
    }

    /// Feed one sample to the wait for still pressure; take the reference
    /// once it is still.
    fn settle_with(&mut self, raw: &RawSample, device_us: u64, now_ns: u64) {
        let Some(settler) = self.settling.as_mut() else {
            return;
        };
        if raw.duty[..self.n].iter().any(|&d| d != 0) {
            settler.interrupt();
            return;
        }
        let abs = self.model.convert(raw).pressure_abs_kpa;
        let Some(window) = settler.push(device_us, abs, *raw) else {
            return;
        };
        let began = settler.began_ns;
        if self.model.capture_atmospheric(&window).is_err() {
            // Cannot happen (the settler checked the range); keep waiting.
            settler.interrupt();
            return;
        }
        self.settling = None;
        self.counters.references_taken += 1;
        let reference = AtmosphericReference {
            atmospheric_kpa: self.model.atmospheric_kpa()[..self.n].to_vec(),
            settle_s: now_ns.saturating_sub(began) as f64 / 1e9,
            samples: window.len(),
            taken_ns: now_ns,
            index: self.counters.references_taken,
        };
        self.reference = Some(reference.clone());
        self.push_event(LinkEvent::ReferenceTaken {
            host_ns: now_ns,
            reference,
        });
    }

    /// The wait for still pressure ran out: `NotSettled`, the old reference stays.
    fn check_settle_timeout(&mut self, now_ns: u64) -> Result<(), PsocError> {
        let timeout = self.config.atmosphere_timeout;
        let Some(settler) = self.settling.as_ref() else {
            return Ok(());
        };
        if now_ns.saturating_sub(settler.began_ns) < timeout.as_nanos() as u64 {
            return Ok(());
        }
        let settler = self.settling.take().expect("checked above");
        self.counters.reference_timeouts += 1;
        self.push_event(LinkEvent::ReferenceNotSettled {
            host_ns: now_ns,
            last_change_kpa: settler.last_change_kpa,
        });
        Err(PsocError::NotSettled(Box::new(NotSettled {
            port: self.port.clone(),
            still_kpa: self.config.atmosphere_still_kpa,
            still: self.config.atmosphere_still,
            after: timeout,
            last_change_kpa: settler.last_change_kpa,
            last_mean_kpa: settler.last_mean_kpa,
            plausible: {
                let (lo, hi) = crate::sensors::PLAUSIBLE_ATMOSPHERE_KPA.into_inner();
                format!("{lo}-{hi} kPa absolute")
            },
        })))
    }

    /// Validate, clamp to the safe maximum and send SET_DUTY. Nothing is
    /// sent when validation fails.
    pub fn set_duty(&mut self, duties: &[f64], now_ns: u64) -> Result<(), PsocError> {
        validate_duties(duties, self.n)?;
        if let Some(detail) = &self.board_changed {
            return Err(PsocError::BoardChanged {
                port: self.port.clone(),
                detail: detail.clone(),
            });
        }
        let mut counts = [0u16; crate::protocol::MAX_CHANNELS];
        let mut applied = vec![0.0; self.n];
        for c in 0..self.n {
            let limit = self.max_duty[c];
            let mut d = duties[c];
            if d > limit {
                d = limit;
                self.counters.clamped += 1;
            }
            // Round, but never above the limit's own count.
            let ceiling = (limit * 65535.0).floor();
            counts[c] = (d * 65535.0).round().min(ceiling).max(0.0) as u16;
            applied[c] = f64::from(counts[c]) / 65535.0;
        }
        let duties =
            Duties::new(&counts[..self.n]).map_err(|e| PsocError::Safety(e.to_string()))?;
        self.send(Message::SetDuty(duties), now_ns)?;
        self.commanded = applied;
        Ok(())
    }

    /// Send VENT (all duties 0 on the device).
    pub fn vent(&mut self, now_ns: u64) -> Result<(), PsocError> {
        self.send(Message::Vent, now_ns)?;
        self.commanded.iter_mut().for_each(|d| *d = 0.0);
        Ok(())
    }

    /// Send HEARTBEAT (feeds the device watchdog).
    pub fn heartbeat(&mut self, now_ns: u64) -> Result<(), PsocError> {
        self.send(Message::Heartbeat, now_ns)
    }

    /// VENT then STOP, best effort (the link may already be gone).
    pub fn shutdown(&mut self, now_ns: u64) {
        let _ = self.vent(now_ns);
        let _ = self.send(Message::Stop, now_ns);
        self.stream_rate = None;
    }

    fn send(&mut self, msg: Message, now_ns: u64) -> Result<(), PsocError> {
        let Some(transport) = self.transport.as_mut() else {
            return Err(PsocError::Disconnected {
                port: self.port.clone(),
            });
        };
        let seq = self.tx_seq;
        let wire = Frame::new(seq, (now_ns / 1000) as u32, msg).to_wire();
        match transport.write_all(&wire) {
            Ok(()) => {}
            Err(TransportError::Disconnected) => {
                self.lost(now_ns);
                return Err(PsocError::Disconnected {
                    port: self.port.clone(),
                });
            }
            Err(e) => return Err(e.into()),
        }
        self.tx_seq = seq.wrapping_add(1);
        self.counters.frames_sent += 1;
        self.last_sent_ns = now_ns;
        if !matches!(msg, Message::Heartbeat | Message::GetInfo) {
            self.awaiting_ack.push_back((seq, msg.msg_type(), now_ns));
        }
        Ok(())
    }

    fn lost(&mut self, now_ns: u64) {
        if self.transport.take().is_some() {
            self.counters.disconnects += 1;
            self.push_event(LinkEvent::Disconnected { host_ns: now_ns });
            self.awaiting_ack.clear();
            self.decoder.clear_pending();
            self.decoder.reset_seq();
            self.clock_sync = ArrivalEstimator::default();
            self.device_time = Unwrap32::default();
        }
    }

    /// Try to open the transport again; on success ask for INFO and resume
    /// the stream. Duties restart at 0: a device that reappears is vented.
    fn try_reconnect(&mut self, now_ns: u64) {
        let interval = self.config.reconnect_interval.as_nanos() as u64;
        if let Some(last) = self.last_reconnect_try_ns {
            if now_ns.saturating_sub(last) < interval {
                return;
            }
        }
        self.last_reconnect_try_ns = Some(now_ns);
        let Some(reopen) = self.reopen.as_mut() else {
            return;
        };
        let Ok(transport) = reopen() else { return };
        self.transport = Some(transport);
        self.counters.reconnects += 1;
        self.push_event(LinkEvent::Reconnected { host_ns: now_ns });
        self.commanded.iter_mut().for_each(|d| *d = 0.0);
        self.awaiting_info = true;
        self.begin_settling(now_ns);
        let _ = self.send(Message::GetInfo, now_ns);
        let _ = self.vent(now_ns);
        if let Some(rate) = self.stream_rate {
            let _ = self.send(Message::Start { rate_hz: rate }, now_ns);
        }
    }

    fn push_event(&mut self, event: LinkEvent) {
        if self.events.len() == MAX_EVENTS {
            self.events.pop_front();
        }
        self.events.push_back(event);
    }

    /// Read and decode whatever has arrived, waiting at most `wait` for the
    /// first byte.
    fn poll_inner(&mut self, now_ns: u64, wait: Duration) -> Result<(), PsocError> {
        if self.transport.is_none() {
            self.try_reconnect(now_ns);
        }
        let Some(transport) = self.transport.as_mut() else {
            return Err(PsocError::Disconnected {
                port: self.port.clone(),
            });
        };
        let mut buf = [0u8; 4096];
        let mut frames = Vec::new();
        let mut taken = 0;
        let mut timeout = wait;
        let mut lost = false;
        while taken < MAX_POLL_BYTES {
            match transport.read(&mut buf, timeout) {
                Ok(0) => break,
                Ok(n) => {
                    taken += n;
                    self.decoder.feed_events(&buf[..n], |ev| frames.push(ev));
                    timeout = Duration::ZERO;
                }
                Err(TransportError::Disconnected) => {
                    lost = true;
                    break;
                }
                Err(e) => return Err(e.into()),
            }
        }
        for event in frames {
            if let DecodeEvent::Frame(frame) = event {
                self.handle(frame, now_ns);
            }
        }
        self.expire_acks(now_ns);
        self.check_settle_timeout(now_ns)?;
        if lost {
            self.lost(now_ns);
            return Err(PsocError::Disconnected {
                port: self.port.clone(),
            });
        }
        Ok(())
    }

    fn expire_acks(&mut self, now_ns: u64) {
        while let Some(&(_, _, sent)) = self.awaiting_ack.front() {
            if now_ns.saturating_sub(sent) < ACK_TIMEOUT_NS {
                break;
            }
            self.awaiting_ack.pop_front();
            self.counters.unacked += 1;
        }
    }

    fn handle(&mut self, frame: Frame, now_ns: u64) {
        match frame.msg {
            Message::Sample(raw) => self.take_sample(frame.t_us, raw, now_ns),
            Message::Ack { seq, .. } => {
                self.counters.acks += 1;
                self.awaiting_ack.retain(|&(s, _, _)| s != seq);
            }
            Message::Nack {
                seq,
                msg_type,
                code,
            } => {
                self.counters.nacks += 1;
                self.awaiting_ack.retain(|&(s, _, _)| s != seq);
                self.push_event(LinkEvent::Nack {
                    host_ns: now_ns,
                    msg_type,
                    code,
                });
            }
            Message::Fault {
                code,
                channel,
                detail,
            } => {
                match code {
                    FaultCode::WatchdogVented => self.counters.faults_watchdog += 1,
                    FaultCode::Overpressure => self.counters.faults_overpressure += 1,
                    FaultCode::AdcFault => self.counters.faults_adc += 1,
                    FaultCode::SupplyOutOfRange => self.counters.faults_supply += 1,
                }
                if matches!(code, FaultCode::WatchdogVented | FaultCode::Overpressure) {
                    // The device vented: our commanded duties no longer hold.
                    self.commanded.iter_mut().for_each(|d| *d = 0.0);
                }
                self.fault_pending = true;
                self.push_event(LinkEvent::Fault {
                    host_ns: now_ns,
                    code,
                    channel,
                    detail,
                });
            }
            Message::Info(info) => {
                // Only expected after a reconnect: the board must be the one the
                // calibration and the duty limits were built for.
                if self.awaiting_info && info != *self.model.info() {
                    let detail = info_difference(self.model.info(), &info);
                    self.fault_pending = true;
                    self.counters.board_changes += 1;
                    self.push_event(LinkEvent::BoardChanged {
                        host_ns: now_ns,
                        detail: detail.clone(),
                    });
                    self.board_changed = Some(detail);
                    let _ = self.vent(now_ns);
                }
                self.awaiting_info = false;
            }
            // Host-to-device messages are never sent by a device: ignore.
            _ => {}
        }
    }

    fn take_sample(&mut self, t_us: u32, raw: RawSample, now_ns: u64) {
        if raw.channels() != self.n {
            self.fault_pending = true;
            return;
        }
        let device_us = self.device_time.extend(t_us);
        let host_ns = self.clock_sync.arrival_ns(device_us, now_ns);
        let mut reading = self.reading(&raw, host_ns, Some(device_us));
        if self.fault_pending {
            reading.flags |= flags::FAULT;
        }
        self.fault_pending = false;
        self.latest = Some(reading);
        let before = self.counters.references_taken;
        self.settle_with(&raw, device_us, now_ns);
        if self.counters.references_taken != before {
            // The newest reading was converted against the old reference.
            let old = self.latest.take().expect("set above");
            let mut fresh = self.reading(&raw, old.host_ns, old.device_us);
            fresh.flags |= old.flags & flags::FAULT;
            self.latest = Some(fresh);
        }
    }

    /// Convert one SAMPLE into a reading in physical units.
    fn reading(&self, raw: &RawSample, host_ns: u64, device_us: Option<u64>) -> Reading {
        to_reading(&self.model, &self.commanded, raw, host_ns, device_us)
    }
}

/// The INFO fields that differ, `name before -> after`.
fn info_difference(before: &Info, after: &Info) -> String {
    let mut out = Vec::new();
    macro_rules! compare {
        ($($name:ident),*) => {$(
            if before.$name != after.$name {
                out.push(format!("{} {:?} -> {:?}", stringify!($name), before.$name, after.$name));
            }
        )*};
    }
    compare!(
        serial,
        fw_version,
        protocol_version,
        n_channels,
        adc_bits,
        pwm_bits,
        adc_vref_mv,
        supply_divider_milli,
        pwm_high_mv,
        max_rate_hz,
        watchdog_ms,
        overpressure_counts
    );
    out.join(", ")
}

/// How long one handshake read may block: zero in virtual time (the clock
/// is advanced instead), a short slice in real time.
fn wait_slice(clock: &dyn Clock) -> Duration {
    if clock.is_virtual() {
        Duration::ZERO
    } else {
        Duration::from_millis(5)
    }
}

impl Source for PsocLink {
    fn name(&self) -> &str {
        "psoc"
    }
    fn channels(&self) -> &[String] {
        &self.channels
    }
    fn poll(&mut self, now_ns: u64) -> Result<(), SourceError> {
        self.poll_inner(now_ns, Duration::ZERO)
            .map_err(|e| match e {
                PsocError::Disconnected { .. } => SourceError::Disconnected {
                    name: "psoc".into(),
                },
                PsocError::Transport(t) => SourceError::Transport(t),
                other => SourceError::Protocol {
                    name: "psoc".into(),
                    detail: other.to_string(),
                },
            })
    }
    fn latest(&self) -> Option<&Reading> {
        self.latest.as_ref()
    }
    fn stats(&self) -> SourceStats {
        let d = self.decoder.stats();
        SourceStats {
            packets: d.frames,
            malformed: d.malformed,
            gaps: d.dropped_frames,
            crc_errors: d.crc_errors,
            disconnects: self.counters.disconnects,
            duplicates: d.duplicates,
            reordered: d.reordered,
            ..SourceStats::default()
        }
    }
}
