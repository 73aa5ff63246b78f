//! The PSoC firmware: protocol v1 (docs/protocol.md) as a state machine that
//! talks only to the [`Hal`]. No allocation, no OS, no floating point in the
//! control path, so it ports to the PSoC's main loop as it is: call
//! [`Firmware::poll`] as often as possible.
use psg_io::codec::{DecodeEvent, StreamDecoder};
use psg_io::protocol::{
    sample_flags, Duties, FaultCode, Frame, Info, Message, NackCode, RawSample, FAULT_ALL_CHANNELS,
    MAX_CHANNELS, MAX_WIRE,
};

use super::hal::{AdcInput, Hal};

/// Period of the safety scan (overpressure, supply) while not streaming, µs.
const SAFETY_SCAN_US: u64 = 10_000;

/// What the firmware knows about its board (flashed calibration).
#[derive(Clone, Copy, Debug)]
pub struct BoardInfo {
    /// The INFO frame it answers GET_INFO with.
    pub info: Info,
    /// Supply channel counts outside this range raise SUPPLY_OUT_OF_RANGE.
    pub supply_counts_range: (u16, u16),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Idle,
    /// Streaming at `rate_hz`; tick k is due at `start_us + k·10^6/rate_hz`.
    Streaming {
        rate_hz: u16,
        start_us: u64,
        tick: u64,
    },
}

/// Counters a debugger (or the emulator's tests) can read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FirmwareStats {
    pub frames_received: u64,
    pub frames_rejected: u64,
    pub nacks_sent: u64,
    pub samples_sent: u64,
    /// Frames the USB endpoint had no room for.
    pub tx_dropped: u64,
    /// Sample ticks skipped because the main loop fell behind.
    pub ticks_missed: u64,
}

pub struct Firmware {
    board: BoardInfo,
    n: usize,
    state: State,
    decoder: StreamDecoder,
    seq: u16,
    duties: [u16; MAX_CHANNELS],
    vented: bool,
    /// 64-bit extension of the wrapping hardware timer.
    now_us: u64,
    last_timer: u32,
    /// Time of the last valid host frame; None until the host first speaks
    /// (the watchdog guards a host session, it does not fire at power-up).
    last_host_us: Option<u64>,
    watchdog_flag: bool,
    overpressure_latched: bool,
    supply_latched: bool,
    next_scan_us: u64,
    stats: FirmwareStats,
}

impl Firmware {
    /// Power-up: idle, every duty 0.
    pub fn new<H: Hal>(board: BoardInfo, hal: &mut H) -> Firmware {
        let n = usize::from(board.info.n_channels).min(MAX_CHANNELS);
        let timer = hal.micros();
        for ch in 0..n {
            hal.pwm_write(ch as u8, 0);
        }
        Firmware {
            board,
            n,
            state: State::Idle,
            decoder: StreamDecoder::new(),
            seq: 0,
            duties: [0; MAX_CHANNELS],
            vented: false,
            now_us: u64::from(timer),
            last_timer: timer,
            last_host_us: None,
            watchdog_flag: false,
            overpressure_latched: false,
            supply_latched: false,
            next_scan_us: u64::from(timer),
            stats: FirmwareStats::default(),
        }
    }

    pub fn state(&self) -> State {
        self.state
    }

    pub fn duties(&self) -> &[u16] {
        &self.duties[..self.n]
    }

    pub fn is_vented(&self) -> bool {
        self.vented
    }

    pub fn stats(&self) -> FirmwareStats {
        self.stats
    }

    /// One pass of the main loop: take in USB bytes, answer commands, run the
    /// watchdog, take a sample when one is due.
    pub fn poll<H: Hal>(&mut self, hal: &mut H) {
        self.update_clock(hal);
        let mut buf = [0u8; 64];
        loop {
            let n = hal.usb_read(&mut buf);
            if n == 0 {
                break;
            }
            let mut events = [None; 64];
            let mut count = 0;
            // Collect first: the handlers need &mut self, the decoder is a field.
            self.decoder.feed_events(&buf[..n], |ev| {
                if count < events.len() {
                    events[count] = Some(ev);
                    count += 1;
                }
            });
            for ev in events.iter().take(count).flatten() {
                self.on_event(*ev, hal);
            }
        }
        self.run_watchdog(hal);
        self.run_sampling(hal);
    }

    fn update_clock<H: Hal>(&mut self, hal: &H) {
        let t = hal.micros();
        self.now_us += u64::from(t.wrapping_sub(self.last_timer));
        self.last_timer = t;
    }

    fn on_event<H: Hal>(&mut self, ev: DecodeEvent, hal: &mut H) {
        match ev {
            DecodeEvent::Frame(frame) => {
                self.stats.frames_received += 1;
                self.last_host_us = Some(self.now_us);
                self.on_command(frame, hal);
            }
            DecodeEvent::Rejected { error, header } => {
                self.stats.frames_rejected += 1;
                // Only a CRC-valid header can be answered: its seq is trustworthy.
                if let (Some(h), Some(code)) = (header, error.nack_code()) {
                    self.nack(h.seq, h.msg_type, code, hal);
                }
            }
        }
    }

    fn on_command<H: Hal>(&mut self, frame: Frame, hal: &mut H) {
        let (seq, ty) = (frame.seq, frame.msg.msg_type() as u8);
        match frame.msg {
            Message::GetInfo => self.send(Message::Info(self.board.info), hal),
            Message::Start { rate_hz } => {
                if rate_hz == 0 || rate_hz > self.board.info.max_rate_hz {
                    return self.nack(seq, ty, NackCode::BadArgument, hal);
                }
                // The first tick is now: the host sees a sample at once.
                self.state = State::Streaming {
                    rate_hz,
                    start_us: self.now_us,
                    tick: 0,
                };
                self.ack(seq, ty, hal);
            }
            Message::Stop => {
                self.state = State::Idle;
                self.ack(seq, ty, hal);
            }
            Message::SetDuty(d) => {
                if usize::from(d.n_channels) != self.n {
                    return self.nack(seq, ty, NackCode::BadLength, hal);
                }
                self.vented = false;
                self.apply_duties(d, hal);
                self.ack(seq, ty, hal);
            }
            Message::Heartbeat => {}
            Message::Vent => {
                self.vent(hal);
                self.ack(seq, ty, hal);
            }
            // Device-to-host types are not commands.
            Message::Info(_)
            | Message::Sample(_)
            | Message::Ack { .. }
            | Message::Nack { .. }
            | Message::Fault { .. } => self.nack(seq, ty, NackCode::UnknownType, hal),
        }
    }

    fn apply_duties<H: Hal>(&mut self, d: Duties, hal: &mut H) {
        for ch in 0..self.n {
            self.duties[ch] = d.duty[ch];
            hal.pwm_write(ch as u8, d.duty[ch]);
        }
    }

    /// Every duty to 0: each regulator exhausts its finger.
    fn vent<H: Hal>(&mut self, hal: &mut H) {
        self.vented = true;
        for ch in 0..self.n {
            self.duties[ch] = 0;
            hal.pwm_write(ch as u8, 0);
        }
    }

    fn run_watchdog<H: Hal>(&mut self, hal: &mut H) {
        let Some(last) = self.last_host_us else {
            return;
        };
        let silent_us = self.now_us - last;
        if silent_us >= u64::from(self.board.info.watchdog_ms) * 1000 {
            self.vent(hal);
            self.watchdog_flag = true;
            // Once per silence: re-armed by the next valid host frame.
            self.last_host_us = None;
            let detail = (silent_us / 1000).min(u64::from(u16::MAX)) as u16;
            self.send(
                Message::Fault {
                    code: FaultCode::WatchdogVented,
                    channel: FAULT_ALL_CHANNELS,
                    detail,
                },
                hal,
            );
        }
    }

    fn run_sampling<H: Hal>(&mut self, hal: &mut H) {
        if let State::Streaming {
            rate_hz,
            start_us,
            tick,
        } = self.state
        {
            let due = |k: u64| start_us + k * 1_000_000 / u64::from(rate_hz);
            if self.now_us < due(tick) {
                return;
            }
            // Catch up without a burst: skip (and count) ticks already past.
            let mut next = tick + 1;
            while due(next) <= self.now_us {
                next += 1;
                self.stats.ticks_missed += 1;
            }
            self.state = State::Streaming {
                rate_hz,
                start_us,
                tick: next,
            };
            let sample = self.read_sample(hal);
            self.send(Message::Sample(sample), hal);
            self.watchdog_flag = false; // reported: the flag means "since the last sample"
            self.stats.samples_sent += 1;
            self.next_scan_us = self.now_us + SAFETY_SCAN_US;
        } else if self.now_us >= self.next_scan_us {
            self.next_scan_us = self.now_us + SAFETY_SCAN_US;
            let _ = self.read_sample(hal); // the safety checks run inside
        }
    }

    /// Convert every input once, then run the safety checks on the readings.
    fn read_sample<H: Hal>(&mut self, hal: &mut H) -> RawSample {
        let mut s = RawSample {
            n_channels: self.n as u8,
            ..RawSample::default()
        };
        s.supply = hal.adc_read(AdcInput::Supply);
        for ch in 0..self.n {
            let c = ch as u8;
            s.pressure[ch] = hal.adc_read(AdcInput::Pressure(c));
            s.flex[ch] = hal.adc_read(AdcInput::Flex(c));
            s.monitor[ch] = hal.adc_read(AdcInput::Monitor(c));
        }
        self.check_overpressure(&s, hal);
        self.check_supply(s.supply, hal);
        if self.vented {
            s.flags |= sample_flags::VENTED;
        }
        if self.watchdog_flag {
            s.flags |= sample_flags::WATCHDOG;
        }
        if self.overpressure_latched {
            s.flags |= sample_flags::OVERPRESSURE;
        }
        s.duty[..self.n].copy_from_slice(&self.duties[..self.n]);
        s
    }

    fn check_overpressure<H: Hal>(&mut self, s: &RawSample, hal: &mut H) {
        let limit = self.board.info.overpressure_counts;
        let worst = (0..self.n).max_by_key(|&ch| s.pressure[ch]).unwrap_or(0);
        if s.pressure[worst] > limit {
            if !self.overpressure_latched {
                // Vent first, report second: the finger must not wait for the USB.
                self.overpressure_latched = true;
                self.vent(hal);
                self.send(
                    Message::Fault {
                        code: FaultCode::Overpressure,
                        channel: worst as u8,
                        detail: s.pressure[worst],
                    },
                    hal,
                );
            }
        } else {
            self.overpressure_latched = false;
        }
    }

    fn check_supply<H: Hal>(&mut self, counts: u16, hal: &mut H) {
        let (lo, hi) = self.board.supply_counts_range;
        let bad = counts < lo || counts > hi;
        if bad && !self.supply_latched {
            self.send(
                Message::Fault {
                    code: FaultCode::SupplyOutOfRange,
                    channel: FAULT_ALL_CHANNELS,
                    detail: counts,
                },
                hal,
            );
        }
        self.supply_latched = bad;
    }

    fn ack<H: Hal>(&mut self, seq: u16, msg_type: u8, hal: &mut H) {
        self.send(Message::Ack { seq, msg_type }, hal);
    }

    fn nack<H: Hal>(&mut self, seq: u16, msg_type: u8, code: NackCode, hal: &mut H) {
        self.stats.nacks_sent += 1;
        self.send(
            Message::Nack {
                seq,
                msg_type,
                code,
            },
            hal,
        );
    }

    /// Frame, stamp (the sample clock) and queue one message; every frame takes a seq.
    fn send<H: Hal>(&mut self, msg: Message, hal: &mut H) {
        let frame = Frame::new(self.seq, self.now_us as u32, msg);
        self.seq = self.seq.wrapping_add(1);
        let mut wire = [0u8; MAX_WIRE];
        let n = frame.encode_into(&mut wire);
        if !hal.usb_write(&wire[..n]) {
            self.stats.tx_dropped += 1;
        }
    }
}
