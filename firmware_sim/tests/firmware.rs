//! The firmware state machine on a scripted test HAL: commands, replies,
//! watchdog, overpressure, sampling rate, NACK codes.
use firmware_sim::firmware::{AdcInput, BoardInfo, Firmware, Hal, State};
use psg_io::codec::StreamDecoder;
use psg_io::protocol::{
    crc16, sample_flags, Duties, FaultCode, Frame, Info, Message, MsgType, NackCode,
    FAULT_ALL_CHANNELS,
};

/// A board whose ADC returns what the test sets and whose USB is two byte queues.
struct TestHal {
    t_us: u32,
    pressure: [u16; 3],
    pwm: [u16; 3],
    rx: Vec<u8>,
    tx: Vec<u8>,
}

impl Hal for TestHal {
    fn micros(&self) -> u32 {
        self.t_us
    }
    fn adc_read(&mut self, input: AdcInput) -> u16 {
        match input {
            AdcInput::Supply => 2048,
            AdcInput::Pressure(i) => self.pressure[usize::from(i)],
            AdcInput::Flex(i) => 3000 + u16::from(i),
            AdcInput::Monitor(i) => 900 + u16::from(i),
        }
    }
    fn pwm_write(&mut self, ch: u8, duty: u16) {
        self.pwm[usize::from(ch)] = duty;
    }
    fn usb_read(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.rx.len());
        buf[..n].copy_from_slice(&self.rx[..n]);
        self.rx.drain(..n);
        n
    }
    fn usb_write(&mut self, bytes: &[u8]) -> bool {
        self.tx.extend_from_slice(bytes);
        true
    }
}

fn board() -> BoardInfo {
    BoardInfo {
        info: Info {
            fw_version: [0, 1, 0],
            protocol_version: 1,
            adc_bits: 12,
            pwm_bits: 16,
            n_channels: 3,
            adc_vref_mv: 5000,
            supply_divider_milli: 2000,
            pwm_high_mv: 5000,
            max_rate_hz: 1000,
            watchdog_ms: 500,
            overpressure_counts: 3944,
            serial: 42,
        },
        supply_counts_range: (1900, 2200),
    }
}

struct Bench {
    fw: Firmware,
    hal: TestHal,
    decoder: StreamDecoder,
    host_seq: u16,
}

impl Bench {
    fn new() -> Bench {
        let mut hal = TestHal {
            t_us: 1_000,
            pressure: [1000; 3],
            pwm: [7; 3],
            rx: vec![],
            tx: vec![],
        };
        let fw = Firmware::new(board(), &mut hal);
        Bench {
            fw,
            hal,
            decoder: StreamDecoder::new(),
            host_seq: 0,
        }
    }

    fn send(&mut self, msg: Message) -> u16 {
        let seq = self.host_seq;
        self.host_seq += 1;
        Frame::new(seq, 0, msg).encode(&mut self.hal.rx);
        seq
    }

    /// Poll every `step_us` until `t_us`, returning every frame the device sent.
    fn run_until(&mut self, t_us: u32, step_us: u32) -> Vec<Frame> {
        self.fw.poll(&mut self.hal);
        while self.hal.t_us < t_us {
            self.hal.t_us += step_us;
            self.fw.poll(&mut self.hal);
        }
        self.frames()
    }

    fn frames(&mut self) -> Vec<Frame> {
        let mut out = vec![];
        let bytes = std::mem::take(&mut self.hal.tx);
        self.decoder.feed(&bytes, |f| out.push(f));
        out
    }
}

#[test]
fn get_info_answers_info_and_power_up_is_vented_idle() {
    let mut b = Bench::new();
    assert_eq!(b.hal.pwm, [0; 3], "duties are 0 after power-up");
    b.send(Message::GetInfo);
    let frames = b.run_until(1_000, 100);
    assert_eq!(frames.len(), 1);
    assert_eq!(frames[0].msg, Message::Info(board().info));
    assert_eq!(b.fw.state(), State::Idle);
    // Idle: nothing else is emitted (well before the watchdog).
    assert!(b.run_until(300_000, 1000).is_empty());
}

#[test]
fn start_streams_at_its_own_rate_with_sample_clock_stamps() {
    let mut b = Bench::new();
    let seq = b.send(Message::Start { rate_hz: 100 });
    // Feed the watchdog so it stays out of the way.
    let mut frames = vec![];
    for k in 0..10 {
        b.send(Message::Heartbeat);
        frames.extend(b.run_until(1_000 + 100_000 * (k + 1), 100));
    }
    assert_eq!(
        frames[0].msg,
        Message::Ack {
            seq,
            msg_type: MsgType::Start as u8
        }
    );
    let samples: Vec<_> = frames
        .iter()
        .filter(|f| matches!(f.msg, Message::Sample(_)))
        .collect();
    // 1 s at 100 Hz, the first tick at START: 100 or 101 samples.
    assert!(
        (100..=101).contains(&samples.len()),
        "{} samples",
        samples.len()
    );
    for w in samples.windows(2) {
        assert_eq!(
            w[1].t_us - w[0].t_us,
            10_000,
            "ticks 10 ms apart on the device clock"
        );
    }
    // seq counts every frame the device sends, without gaps.
    for w in frames.windows(2) {
        assert_eq!(w[1].seq, w[0].seq.wrapping_add(1));
    }
    if let Message::Sample(s) = samples[0].msg {
        assert_eq!(s.n_channels, 3);
        assert_eq!(s.supply, 2048);
        assert_eq!(&s.flex[..3], &[3000, 3001, 3002]);
        assert_eq!(&s.monitor[..3], &[900, 901, 902]);
    }
    let seq = b.send(Message::Stop);
    let frames = b.run_until(1_200_000, 100);
    assert_eq!(
        frames.last().unwrap().msg,
        Message::Ack {
            seq,
            msg_type: MsgType::Stop as u8
        }
    );
    assert_eq!(b.fw.state(), State::Idle);
}

#[test]
fn set_duty_applies_and_vent_zeroes() {
    let mut b = Bench::new();
    let seq = b.send(Message::SetDuty(Duties::new(&[100, 200, 300]).unwrap()));
    let frames = b.run_until(2_000, 100);
    assert_eq!(
        frames[0].msg,
        Message::Ack {
            seq,
            msg_type: MsgType::SetDuty as u8
        }
    );
    assert_eq!(b.hal.pwm, [100, 200, 300]);
    assert!(!b.fw.is_vented());
    let seq = b.send(Message::Vent);
    let frames = b.run_until(3_000, 100);
    assert_eq!(
        frames[0].msg,
        Message::Ack {
            seq,
            msg_type: MsgType::Vent as u8
        }
    );
    assert_eq!(b.hal.pwm, [0; 3]);
    assert!(b.fw.is_vented());
}

#[test]
fn nack_codes() {
    let mut b = Bench::new();
    // Wrong channel count.
    let s1 = b.send(Message::SetDuty(Duties::new(&[1, 2]).unwrap()));
    // Rate 0 and above max_rate_hz.
    let s2 = b.send(Message::Start { rate_hz: 0 });
    let s3 = b.send(Message::Start { rate_hz: 1001 });
    // A device-to-host type sent by the host.
    let s4 = b.send(Message::Ack {
        seq: 0,
        msg_type: 1,
    });
    // Hand-built frames: unknown type 0x42, bad version 2, bad payload length for STOP.
    let raw = |version: u8, ty: u8, seq: u16, payload: &[u8]| {
        let mut r = vec![version, ty];
        r.extend_from_slice(&seq.to_le_bytes());
        r.extend_from_slice(&0u32.to_le_bytes());
        r.extend_from_slice(payload);
        let crc = crc16(&r);
        r.extend_from_slice(&crc.to_le_bytes());
        let mut wire = vec![0u8; corncobs::max_encoded_len(r.len())];
        let n = corncobs::encode_buf(&r, &mut wire); // includes the 0x00 terminator
        wire.truncate(n);
        wire
    };
    b.hal.rx.extend(raw(1, 0x42, 500, &[]));
    b.hal.rx.extend(raw(2, 0x01, 501, &[]));
    b.hal.rx.extend(raw(1, 0x03, 502, &[9]));
    // A CRC error is dropped silently: its seq cannot be trusted.
    let mut bad = raw(1, 0x01, 503, &[]);
    bad[3] ^= 0x10;
    b.hal.rx.extend(bad);
    let frames = b.run_until(2_000, 100);
    let nacks: Vec<_> = frames.iter().map(|f| f.msg).collect();
    assert_eq!(
        nacks,
        vec![
            Message::Nack {
                seq: s1,
                msg_type: 0x04,
                code: NackCode::BadLength
            },
            Message::Nack {
                seq: s2,
                msg_type: 0x02,
                code: NackCode::BadArgument
            },
            Message::Nack {
                seq: s3,
                msg_type: 0x02,
                code: NackCode::BadArgument
            },
            Message::Nack {
                seq: s4,
                msg_type: 0x83,
                code: NackCode::UnknownType
            },
            Message::Nack {
                seq: 500,
                msg_type: 0x42,
                code: NackCode::UnknownType
            },
            Message::Nack {
                seq: 501,
                msg_type: 0x01,
                code: NackCode::BadVersion
            },
            Message::Nack {
                seq: 502,
                msg_type: 0x03,
                code: NackCode::BadLength
            },
        ]
    );
    assert_eq!(b.fw.state(), State::Idle);
    assert_eq!(b.hal.pwm, [0; 3]);
}

#[test]
fn watchdog_vents_at_500_ms_and_faults_once() {
    let mut b = Bench::new();
    b.send(Message::SetDuty(
        Duties::new(&[30000, 30000, 30000]).unwrap(),
    ));
    b.send(Message::Start { rate_hz: 10 });
    let frames = b.run_until(1_000 + 499_000, 1000);
    assert!(
        frames
            .iter()
            .all(|f| !matches!(f.msg, Message::Fault { .. })),
        "no fault before 500 ms"
    );
    assert_eq!(b.hal.pwm, [30000; 3]);
    let frames = b.run_until(1_000 + 2_000_000, 1000);
    let faults: Vec<_> = frames
        .iter()
        .filter(|f| matches!(f.msg, Message::Fault { .. }))
        .collect();
    assert_eq!(faults.len(), 1, "FAULT exactly once per silence");
    assert_eq!(
        faults[0].msg,
        Message::Fault {
            code: FaultCode::WatchdogVented,
            channel: FAULT_ALL_CHANNELS,
            detail: 500
        }
    );
    assert_eq!(faults[0].t_us, 501_000);
    assert_eq!(b.hal.pwm, [0; 3]);
    // Streaming continued: the host sees the vent, with the watchdog bit once.
    let samples: Vec<_> = frames
        .iter()
        .filter_map(|f| {
            if let Message::Sample(s) = f.msg {
                Some(s)
            } else {
                None
            }
        })
        .collect();
    assert!(samples.len() >= 14);
    assert!(samples
        .iter()
        .all(|s| s.flags & sample_flags::VENTED != 0 && s.duty[..3] == [0; 3]));
    assert_eq!(
        samples
            .iter()
            .filter(|s| s.flags & sample_flags::WATCHDOG != 0)
            .count(),
        1
    );
    // Stays vented until SET_DUTY.
    b.send(Message::SetDuty(Duties::new(&[5, 6, 7]).unwrap()));
    b.run_until(2_100_000, 1000);
    assert_eq!(b.hal.pwm, [5, 6, 7]);
    assert!(!b.fw.is_vented());
}

#[test]
fn overpressure_vents_and_faults_then_accepts_new_duties() {
    let mut b = Bench::new();
    b.send(Message::SetDuty(
        Duties::new(&[60000, 60000, 60000]).unwrap(),
    ));
    b.run_until(5_000, 1000);
    b.hal.pressure = [1000, 3990, 1000];
    // Idle: the safety scan still catches it within its 10 ms period.
    let frames = b.run_until(20_000, 1000);
    assert_eq!(
        frames
            .iter()
            .filter(|f| matches!(f.msg, Message::Fault { .. }))
            .count(),
        1
    );
    let fault = frames
        .iter()
        .find(|f| matches!(f.msg, Message::Fault { .. }))
        .unwrap();
    assert_eq!(
        fault.msg,
        Message::Fault {
            code: FaultCode::Overpressure,
            channel: 1,
            detail: 3990
        }
    );
    assert_eq!(b.hal.pwm, [0; 3]);
    // Still high: no second FAULT (latched); samples carry the flag.
    b.send(Message::Start { rate_hz: 100 });
    let frames = b.run_until(60_000, 1000);
    assert!(frames
        .iter()
        .all(|f| !matches!(f.msg, Message::Fault { .. })));
    assert!(frames
        .iter()
        .any(|f| matches!(f.msg, Message::Sample(s) if s.flags & sample_flags::OVERPRESSURE != 0)));
    b.hal.pressure = [1000; 3];
    b.send(Message::SetDuty(Duties::new(&[100, 100, 100]).unwrap()));
    b.run_until(80_000, 1000);
    assert_eq!(b.hal.pwm, [100; 3]);
}

#[test]
fn timer_wrap_does_not_disturb_sampling() {
    let mut b = Bench::new();
    b.hal.t_us = u32::MAX - 50_000;
    b.fw = Firmware::new(board(), &mut b.hal);
    b.send(Message::Start { rate_hz: 100 });
    let frames = b.run_until(u32::MAX - 1_000, 1000);
    b.send(Message::Heartbeat);
    let mut all = frames;
    b.hal.t_us = b.hal.t_us.wrapping_add(1000);
    b.fw.poll(&mut b.hal);
    for _ in 0..60 {
        b.hal.t_us = b.hal.t_us.wrapping_add(1000);
        b.fw.poll(&mut b.hal);
    }
    all.extend(b.frames());
    let stamps: Vec<u32> = all
        .iter()
        .filter(|f| matches!(f.msg, Message::Sample(_)))
        .map(|f| f.t_us)
        .collect();
    assert!(stamps.len() >= 10);
    for w in stamps.windows(2) {
        assert_eq!(w[1].wrapping_sub(w[0]), 10_000);
    }
}
