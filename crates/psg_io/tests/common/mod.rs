//! A small protocol-v1 device for the transport, link and sampler tests: it
//! answers commands, streams SAMPLE frames on its own clock and records what
//! it received. Built on the real Frame/StreamDecoder, driven either by a
//! thread (real time) or by a VirtualClock hook (virtual time).
#![allow(dead_code)]
use std::sync::mpsc;
use std::time::{Duration, Instant};

use psg_io::codec::StreamDecoder;
use psg_io::protocol::{Frame, Info, Message, NackCode, RawSample};
use psg_io::sensors::Calibration;
use psg_io::transport::{Transport, TransportError};

/// INFO of the test board: 3 channels, 12-bit ADC at 5 V, 1:2 supply
/// divider, 10 V at 100 % duty (so 290 kPa is duty 0.58).
pub fn test_info() -> Info {
    Info {
        fw_version: [1, 2, 3],
        protocol_version: 1,
        adc_bits: 12,
        pwm_bits: 16,
        n_channels: 3,
        adc_vref_mv: 5000,
        supply_divider_milli: 2000,
        pwm_high_mv: 10_000,
        max_rate_hz: 1000,
        watchdog_ms: 500,
        overpressure_counts: 3900,
        serial: 4242,
    }
}

/// The device's state and everything it saw.
pub struct TestDevice {
    pub transport: Box<dyn Transport>,
    decoder: StreamDecoder,
    pub info: Info,
    seq: u16,
    /// Commands received, in order.
    pub received: Vec<Message>,
    pub duty: [u16; 3],
    /// Streaming rate, if started.
    pub rate_hz: Option<u16>,
    /// Device clock of the next SAMPLE, µs since boot.
    next_sample_us: u64,
    /// Do not answer GET_INFO (a dead board).
    pub mute: bool,
    /// Atmospheric pressure this "room" has, kPa absolute.
    pub atmosphere_kpa: f64,
    /// Gauge pressure left over from a pressurised run, venting while the
    /// duty is 0: `(kPa at since_us, time constant s, since_us)`.
    pub residual: Option<(f64, f64, u64)>,
    /// A stuck pressure sensor: every channel reads this, kPa absolute.
    pub stuck_abs_kpa: Option<f64>,
    pub disconnected: bool,
}

impl TestDevice {
    pub fn new(transport: Box<dyn Transport>) -> Self {
        TestDevice {
            transport,
            decoder: StreamDecoder::new(),
            info: test_info(),
            seq: 0,
            received: Vec::new(),
            duty: [0; 3],
            rate_hz: None,
            next_sample_us: 0,
            mute: false,
            atmosphere_kpa: 98.0,
            residual: None,
            stuck_abs_kpa: None,
            disconnected: false,
        }
    }

    pub fn send(&mut self, t_us: u64, msg: Message) {
        let wire = Frame::new(self.seq, t_us as u32, msg).to_wire();
        self.seq = self.seq.wrapping_add(1);
        if self.transport.write_all(&wire).is_err() {
            self.disconnected = true;
        }
    }

    /// Take in and answer every command that has arrived.
    pub fn serve(&mut self, t_us: u64, wait: Duration) {
        let mut buf = [0u8; 1024];
        let mut frames = Vec::new();
        let mut timeout = wait;
        loop {
            match self.transport.read(&mut buf, timeout) {
                Ok(0) => break,
                Ok(n) => self.decoder.feed(&buf[..n], |f| frames.push(f)),
                Err(TransportError::Disconnected) => {
                    self.disconnected = true;
                    break;
                }
                Err(e) => panic!("test device transport failed: {e}"),
            }
            timeout = Duration::ZERO;
        }
        for frame in frames {
            self.answer(frame, t_us);
        }
    }

    fn answer(&mut self, frame: Frame, t_us: u64) {
        self.received.push(frame.msg);
        let ack = Message::Ack {
            seq: frame.seq,
            msg_type: frame.msg.msg_type() as u8,
        };
        match frame.msg {
            Message::GetInfo if !self.mute => self.send(t_us, Message::Info(self.info)),
            Message::Start { rate_hz } => {
                self.rate_hz = Some(rate_hz);
                self.next_sample_us = t_us;
                self.send(t_us, ack);
            }
            Message::Stop => {
                self.rate_hz = None;
                self.send(t_us, ack);
            }
            Message::SetDuty(d) if d.n_channels == 3 => {
                self.duty.copy_from_slice(d.as_slice());
                self.send(t_us, ack);
            }
            Message::SetDuty(_) => {
                let nack = Message::Nack {
                    seq: frame.seq,
                    msg_type: frame.msg.msg_type() as u8,
                    code: NackCode::BadLength,
                };
                self.send(t_us, nack)
            }
            Message::Vent => {
                self.duty = [0; 3];
                self.send(t_us, ack);
            }
            _ => {}
        }
    }

    /// The SAMPLE this device reports now: pressure follows the regulator set
    /// point at once, flex at 2.5 V, monitor from the set point.
    pub fn sample(&self) -> RawSample {
        let cal = Calibration::default_gripper(3);
        let vs = 5.0;
        let to_counts = |v: f64| ((v / 5.0) * 4095.0).round().clamp(0.0, 4095.0) as u16;
        let mut s = RawSample {
            n_channels: 3,
            flags: 0,
            supply: to_counts(vs / 2.0),
            ..RawSample::default()
        };
        for c in 0..3 {
            let ch = &cal.channels[c];
            let duty = f64::from(self.duty[c]) / 65535.0;
            let gauge = match (self.duty[c], self.residual) {
                (0, None) => 0.0,
                (0, Some((kpa, tau_s, since_us))) => {
                    let dt_s = self.next_sample_us.saturating_sub(since_us) as f64 / 1e6;
                    kpa * (-dt_s / tau_s).exp()
                }
                _ => ch.regulator.set_kpa(duty, 10.0),
            };
            let abs = self.stuck_abs_kpa.unwrap_or(self.atmosphere_kpa + gauge);
            s.pressure[c] = to_counts(ch.pressure.vout(abs, vs));
            s.flex[c] = to_counts(2.5);
            s.monitor[c] = to_counts(ch.regulator.monitor_volts(gauge));
            s.duty[c] = self.duty[c];
        }
        if self.duty == [0; 3] {
            s.flags |= psg_io::protocol::sample_flags::VENTED;
        }
        s
    }

    /// Emit every SAMPLE due up to device time `t_us`.
    pub fn stream_until(&mut self, t_us: u64) {
        let Some(rate) = self.rate_hz else { return };
        let period = 1_000_000 / u64::from(rate.max(1));
        while self.next_sample_us <= t_us && !self.disconnected {
            let at = self.next_sample_us;
            let sample = self.sample();
            self.send(at, Message::Sample(sample));
            self.next_sample_us += period;
        }
    }

    /// Virtual-time step: answer commands, then stream up to `now_ns`.
    pub fn step_to(&mut self, now_ns: u64) {
        let t_us = now_ns / 1000;
        self.serve(t_us, Duration::ZERO);
        self.stream_until(t_us);
    }
}

/// Run a device on its own thread in real time until the host hangs up or
/// `stop` fires; returns what it received.
pub fn spawn_device(
    transport: Box<dyn Transport>,
    setup: impl FnOnce(&mut TestDevice) + Send + 'static,
) -> (mpsc::Sender<()>, std::thread::JoinHandle<TestDevice>) {
    let (stop, stopped) = mpsc::channel::<()>();
    let handle = std::thread::spawn(move || {
        let mut device = TestDevice::new(transport);
        setup(&mut device);
        let boot = Instant::now();
        while !device.disconnected && stopped.try_recv().is_err() {
            let t_us = boot.elapsed().as_micros() as u64;
            device.serve(t_us, Duration::from_micros(500));
            device.stream_until(boot.elapsed().as_micros() as u64);
        }
        device
    });
    (stop, handle)
}
