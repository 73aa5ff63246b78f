//! Golden byte vectors (tests/data/golden_v1.txt, made by the PyPI cobs + crc
//! packages): every message type encodes to exactly these bytes and decodes back.
use psg_io::codec::StreamDecoder;
use psg_io::protocol::*;

fn golden() -> Vec<(String, Vec<u8>)> {
    include_str!("data/golden_v1.txt")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let (name, hex) = l.split_once(' ').expect("<name> <hex>");
            let bytes = (0..hex.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                .collect();
            (name.to_string(), bytes)
        })
        .collect()
}

fn sample(
    n: usize,
    flags: u8,
    supply: u16,
    p: [u16; 6],
    f: [u16; 6],
    m: [u16; 6],
    d: [u16; 6],
) -> Message {
    Message::Sample(RawSample {
        n_channels: n as u8,
        flags,
        supply,
        pressure: p,
        flex: f,
        monitor: m,
        duty: d,
    })
}

/// The same messages as make_golden_v1.py, built with the Rust types.
fn expected(name: &str) -> Frame {
    let f = Frame::new;
    match name {
        "get_info" => f(1, 1000, Message::GetInfo),
        "start" => f(2, 2000, Message::Start { rate_hz: 10 }),
        "stop" => f(3, 3000, Message::Stop),
        "set_duty" => f(
            4,
            4000,
            Message::SetDuty(Duties::new(&[0, 32768, 65535]).unwrap()),
        ),
        "set_duty_1ch" => f(5, 4500, Message::SetDuty(Duties::new(&[4660]).unwrap())),
        "heartbeat" => f(6, 5000, Message::Heartbeat),
        "vent" => f(7, 6000, Message::Vent),
        "heartbeat_wrap" => f(65535, u32::MAX, Message::Heartbeat),
        "info" => f(
            0,
            123456,
            Message::Info(Info {
                fw_version: [1, 2, 3],
                protocol_version: 1,
                adc_bits: 12,
                pwm_bits: 16,
                n_channels: 3,
                adc_vref_mv: 5000,
                supply_divider_milli: 2000,
                pwm_high_mv: 10000,
                max_rate_hz: 1000,
                watchdog_ms: 500,
                overpressure_counts: 3944,
                serial: 0x1234_5678,
            }),
        ),
        "sample" => f(
            1,
            100000,
            sample(
                3,
                0,
                2048,
                [970, 971, 972, 0, 0, 0],
                [2500, 2510, 2520, 0, 0, 0],
                [819, 1000, 1200, 0, 0, 0],
                [0, 16384, 65535, 0, 0, 0],
            ),
        ),
        "sample_vented_zeros" => f(
            256,
            0,
            sample(
                3,
                sample_flags::VENTED | sample_flags::WATCHDOG,
                0,
                [0; 6],
                [0; 6],
                [0; 6],
                [0; 6],
            ),
        ),
        "sample_6ch_max" => f(
            65535,
            u32::MAX,
            sample(
                6,
                0xFF,
                0xFFFF,
                [0xFFFF; 6],
                [0xFFFF; 6],
                [0xFFFF; 6],
                [0xFFFF; 6],
            ),
        ),
        "ack" => f(
            2,
            100500,
            Message::Ack {
                seq: 4,
                msg_type: MsgType::SetDuty as u8,
            },
        ),
        "nack" => f(
            3,
            100600,
            Message::Nack {
                seq: 0x1234,
                msg_type: 0x07,
                code: NackCode::UnknownType,
            },
        ),
        "nack_busy" => f(
            4,
            100700,
            Message::Nack {
                seq: 9,
                msg_type: MsgType::Start as u8,
                code: NackCode::Busy,
            },
        ),
        "fault_watchdog" => f(
            5,
            600000,
            Message::Fault {
                code: FaultCode::WatchdogVented,
                channel: FAULT_ALL_CHANNELS,
                detail: 512,
            },
        ),
        "fault_overpressure" => f(
            6,
            700000,
            Message::Fault {
                code: FaultCode::Overpressure,
                channel: 1,
                detail: 3950,
            },
        ),
        "fault_adc" => f(
            7,
            800000,
            Message::Fault {
                code: FaultCode::AdcFault,
                channel: FAULT_ALL_CHANNELS,
                detail: 0x8001,
            },
        ),
        "fault_supply" => f(
            8,
            900000,
            Message::Fault {
                code: FaultCode::SupplyOutOfRange,
                channel: FAULT_ALL_CHANNELS,
                detail: 1800,
            },
        ),
        other => panic!("golden vector {other} has no expected frame in this test"),
    }
}

#[test]
fn every_golden_vector_encodes_exactly_and_decodes_back() {
    let vectors = golden();
    for (name, wire) in &vectors {
        let frame = expected(name);
        assert_eq!(
            &frame.to_wire(),
            wire,
            "{name}: encoding differs from the golden bytes"
        );
        assert_eq!(
            Frame::from_wire(wire),
            Ok(frame),
            "{name}: decoding differs"
        );
        assert!(wire.len() <= MAX_WIRE, "{name}: {} bytes", wire.len());
    }
}

#[test]
fn golden_vectors_cover_every_message_type() {
    let types: std::collections::HashSet<MsgType> = golden()
        .iter()
        .map(|(n, _)| expected(n).msg.msg_type())
        .collect();
    for t in MsgType::ALL {
        assert!(types.contains(&t), "no golden vector for {t:?}");
    }
}

#[test]
fn golden_stream_decodes_every_frame_with_no_errors() {
    let vectors = golden();
    let stream: Vec<u8> = vectors.iter().flat_map(|(_, w)| w.clone()).collect();
    let mut dec = StreamDecoder::new();
    let mut got = Vec::new();
    dec.feed(&stream, |f| got.push(f));
    let want: Vec<Frame> = vectors.iter().map(|(n, _)| expected(n)).collect();
    assert_eq!(got, want);
    let s = dec.stats();
    assert_eq!(
        (s.frames, s.crc_errors, s.malformed, s.bytes),
        (want.len() as u64, 0, 0, stream.len() as u64)
    );
}

#[test]
fn longest_frame_is_exactly_one_usb_packet() {
    let wire = golden()
        .into_iter()
        .find(|(n, _)| n == "sample_6ch_max")
        .unwrap()
        .1;
    assert_eq!(wire.len(), 64);
}
