//! Property tests of the framing and the stream decoder.
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use psg_io::codec::{DecoderStats, StreamDecoder};
use psg_io::protocol::*;

fn counts(n: usize) -> impl Strategy<Value = [u16; MAX_CHANNELS]> {
    proptest::collection::vec(any::<u16>(), n).prop_map(|v| {
        let mut a = [0u16; MAX_CHANNELS];
        a[..v.len()].copy_from_slice(&v);
        a
    })
}

fn arb_sample() -> impl Strategy<Value = RawSample> {
    (1usize..=MAX_CHANNELS).prop_flat_map(|n| {
        (
            any::<u8>(),
            any::<u16>(),
            counts(n),
            counts(n),
            counts(n),
            counts(n),
        )
            .prop_map(
                move |(flags, supply, pressure, flex, monitor, duty)| RawSample {
                    n_channels: n as u8,
                    flags,
                    supply,
                    pressure,
                    flex,
                    monitor,
                    duty,
                },
            )
    })
}

fn arb_info() -> impl Strategy<Value = Info> {
    (
        any::<[u8; 3]>(),
        any::<[u8; 4]>(),
        any::<[u16; 6]>(),
        any::<u32>(),
    )
        .prop_map(|(fw, b, w, serial)| Info {
            fw_version: fw,
            protocol_version: b[0],
            adc_bits: b[1],
            pwm_bits: b[2],
            n_channels: b[3],
            adc_vref_mv: w[0],
            supply_divider_milli: w[1],
            pwm_high_mv: w[2],
            max_rate_hz: w[3],
            watchdog_ms: w[4],
            overpressure_counts: w[5],
            serial,
        })
}

fn arb_message() -> impl Strategy<Value = Message> {
    let nack = prop_oneof![
        Just(NackCode::UnknownType),
        Just(NackCode::BadLength),
        Just(NackCode::BadArgument),
        Just(NackCode::BadVersion),
        Just(NackCode::Busy)
    ];
    let fault = prop_oneof![
        Just(FaultCode::WatchdogVented),
        Just(FaultCode::Overpressure),
        Just(FaultCode::AdcFault),
        Just(FaultCode::SupplyOutOfRange)
    ];
    prop_oneof![
        Just(Message::GetInfo),
        any::<u16>().prop_map(|rate_hz| Message::Start { rate_hz }),
        Just(Message::Stop),
        proptest::collection::vec(any::<u16>(), 1..=MAX_CHANNELS)
            .prop_map(|d| Message::SetDuty(Duties::new(&d).unwrap())),
        Just(Message::Heartbeat),
        Just(Message::Vent),
        arb_info().prop_map(Message::Info),
        arb_sample().prop_map(Message::Sample),
        (any::<u16>(), any::<u8>()).prop_map(|(seq, msg_type)| Message::Ack { seq, msg_type }),
        (any::<u16>(), any::<u8>(), nack).prop_map(|(seq, msg_type, code)| Message::Nack {
            seq,
            msg_type,
            code
        }),
        (fault, any::<u8>(), any::<u16>()).prop_map(|(code, channel, detail)| Message::Fault {
            code,
            channel,
            detail
        }),
    ]
}

fn arb_frame() -> impl Strategy<Value = Frame> {
    (any::<u16>(), any::<u32>(), arb_message()).prop_map(|(seq, t_us, msg)| Frame {
        seq,
        t_us,
        msg,
    })
}

fn decode_whole(stream: &[u8]) -> (Vec<Frame>, DecoderStats) {
    let mut dec = StreamDecoder::new();
    let mut out = Vec::new();
    dec.feed(stream, |f| out.push(f));
    (out, dec.stats())
}

fn decode_split(stream: &[u8], cuts: &[usize]) -> (Vec<Frame>, DecoderStats) {
    let mut cuts: Vec<usize> = cuts.iter().map(|c| c % (stream.len() + 1)).collect();
    cuts.sort_unstable();
    let mut dec = StreamDecoder::new();
    let mut out = Vec::new();
    let mut start = 0;
    for c in cuts.into_iter().chain([stream.len()]) {
        dec.feed(&stream[start..c], |f| out.push(f));
        start = c;
    }
    (out, dec.stats())
}

proptest! {
    #[test]
    fn frames_round_trip(frame in arb_frame()) {
        let wire = frame.to_wire();
        prop_assert!(wire.len() <= MAX_WIRE);
        prop_assert_eq!(wire.last(), Some(&0u8));
        prop_assert!(!wire[..wire.len() - 1].contains(&0), "0x00 inside an encoded frame");
        prop_assert_eq!(Frame::from_wire(&wire), Ok(frame));
        let mut raw = [0u8; MAX_RAW];
        let n = frame.to_raw(&mut raw);
        prop_assert_eq!(Frame::from_raw(&raw[..n]), Ok(frame));
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..3000), cuts in proptest::collection::vec(any::<usize>(), 0..20)) {
        let (frames, stats) = decode_split(&bytes, &cuts);
        prop_assert_eq!(stats.bytes, bytes.len() as u64);
        prop_assert_eq!(stats.frames, frames.len() as u64);
        // Each counted outcome ends at a delimiter or is one overlong run.
        let delimiters = bytes.iter().filter(|&&b| b == 0).count() as u64;
        prop_assert!(stats.frames + stats.crc_errors + stats.malformed <= delimiters + bytes.len() as u64 / 64 + 1);
    }

    #[test]
    fn split_anywhere_equals_whole(frames in proptest::collection::vec(arb_frame(), 0..20),
                                   garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..80), 0..20),
                                   cuts in proptest::collection::vec(any::<usize>(), 0..40)) {
        let mut stream = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            if let Some(g) = garbage.get(i) { stream.extend_from_slice(g); }
            f.encode(&mut stream);
        }
        prop_assert_eq!(decode_split(&stream, &cuts), decode_whole(&stream));
    }

    #[test]
    fn garbage_between_frames_resyncs(frames in proptest::collection::vec(arb_frame(), 1..15),
                                      garbage in proptest::collection::vec(proptest::collection::vec(1u8..=255, 1..150), 15),
                                      cuts in proptest::collection::vec(any::<usize>(), 0..30)) {
        // Garbage without 0x00 (worst case: it glues onto the next frame) closed by a delimiter.
        let mut stream = Vec::new();
        for (f, g) in frames.iter().zip(&garbage) {
            stream.extend_from_slice(g);
            stream.push(0);
            f.encode(&mut stream);
        }
        let (got, stats) = decode_split(&stream, &cuts);
        prop_assert_eq!(&got, &frames);
        prop_assert_eq!(stats.frames, frames.len() as u64);
        prop_assert_eq!(stats.crc_errors + stats.malformed, frames.len() as u64, "one rejected chunk per garbage run");
    }

    #[test]
    fn seq_gaps_are_counted_across_the_wrap(start in prop_oneof![65500u16..=65535, any::<u16>()],
                                           steps in proptest::collection::vec(1u16..=6, 1..60)) {
        let mut seq = start;
        let mut stream = Vec::new();
        Frame::new(seq, 0, Message::Heartbeat).encode(&mut stream);
        for &s in &steps {
            seq = seq.wrapping_add(s);
            Frame::new(seq, 0, Message::Heartbeat).encode(&mut stream);
        }
        let (_, stats) = decode_whole(&stream);
        prop_assert_eq!(stats.seq_gaps, steps.iter().filter(|&&s| s != 1).count() as u64);
        prop_assert_eq!(stats.dropped_frames, steps.iter().map(|&s| u64::from(s - 1)).sum::<u64>());
    }
}

proptest! {
    // Fixed seed: a corrupted code byte or an inserted 0x00 is caught by the CRC
    // only with probability 1 − 2^-16, so a random seed could (very rarely) fail.
    #![proptest_config(ProptestConfig { cases: 512, rng_seed: RngSeed::Fixed(0x5053_4721), ..ProptestConfig::default() })]

    #[test]
    fn a_corrupted_byte_is_counted_never_delivered(frame in arb_frame(), pos in any::<usize>(), flip in 1u8..=255) {
        let mut wire = frame.to_wire();
        let i = pos % (wire.len() - 1); // any byte but the delimiter
        wire[i] ^= flip;
        let mut stream = Frame::new(1, 0, Message::Heartbeat).to_wire();
        stream.extend_from_slice(&wire);
        let (got, stats) = decode_whole(&stream);
        prop_assert_eq!(got.len(), 1, "only the intact frame before it may decode: {:?}", got);
        prop_assert!(stats.crc_errors + stats.malformed >= 1);
    }
}

#[test]
fn seq_wrap_is_not_a_gap() {
    let stream: Vec<u8> = [65534u16, 65535, 0, 1]
        .iter()
        .flat_map(|&s| Frame::new(s, 0, Message::Heartbeat).to_wire())
        .collect();
    let (_, s) = decode_whole(&stream);
    assert_eq!((s.frames, s.seq_gaps, s.dropped_frames), (4, 0, 0));
    let stream: Vec<u8> = [65535u16, 2]
        .iter()
        .flat_map(|&s| Frame::new(s, 0, Message::Heartbeat).to_wire())
        .collect();
    let (_, s) = decode_whole(&stream);
    assert_eq!(
        (s.seq_gaps, s.dropped_frames),
        (1, 2),
        "65535 -> 2 misses 0 and 1"
    );
}

#[test]
fn reset_seq_forgets_the_previous_frame() {
    let mut dec = StreamDecoder::new();
    dec.feed(&Frame::new(100, 0, Message::Heartbeat).to_wire(), |_| {});
    dec.reset_seq();
    dec.feed(&Frame::new(7, 0, Message::Heartbeat).to_wire(), |_| {});
    assert_eq!(dec.stats().seq_gaps, 0);
    dec.feed(&Frame::new(9, 0, Message::Heartbeat).to_wire(), |_| {});
    assert_eq!((dec.stats().seq_gaps, dec.stats().dropped_frames), (1, 1));
}

/// Frames with these `seq`s, in this order, through one decoder.
fn decode_seqs(seqs: &[u16]) -> DecoderStats {
    let stream: Vec<u8> = seqs
        .iter()
        .flat_map(|&s| Frame::new(s, 0, Message::Heartbeat).to_wire())
        .collect();
    decode_whole(&stream).1
}

#[test]
fn a_duplicated_frame_is_a_duplicate_not_65535_dropped_frames() {
    let s = decode_seqs(&[10, 11, 11, 12]);
    assert_eq!(
        (s.frames, s.duplicates, s.reordered, s.dropped_frames),
        (4, 1, 0, 0)
    );
}

#[test]
fn a_reordered_pair_is_reordered_not_dropped() {
    let s = decode_seqs(&[65534, 0, 65535, 1]);
    assert_eq!((s.reordered, s.duplicates, s.dropped_frames), (1, 0, 0));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Lose some frames, swap disjoint neighbours, repeat some: only the lost
    /// ones (between the first and the last received) count as dropped.
    #[test]
    fn only_real_gaps_count_as_dropped(start in any::<u16>(),
                                       keep in proptest::collection::vec(any::<bool>(), 2..200),
                                       swaps in proptest::collection::vec(any::<bool>(), 200),
                                       repeats in proptest::collection::vec(0u8..4, 200)) {
        let mut kept: Vec<u16> = Vec::new();
        let last = keep.len() - 1;
        for (i, &k) in keep.iter().enumerate() {
            if k || i == 0 || i == last {
                kept.push(start.wrapping_add(i as u16));
            }
        }
        let lost = keep.len() - kept.len();
        let mut n_swaps = 0;
        let mut i = 1; // the first frame stays first: it starts the count
        while i + 1 < kept.len() {
            if swaps[i] {
                kept.swap(i, i + 1);
                n_swaps += 1;
            }
            i += 2;
        }
        let mut order = Vec::new();
        let mut n_dups = 0;
        for (i, &s) in kept.iter().enumerate() {
            order.push(s);
            if repeats[i] == 0 {
                order.push(s);
                n_dups += 1;
            }
        }
        let stats = decode_seqs(&order);
        prop_assert_eq!(stats.dropped_frames, lost as u64);
        prop_assert_eq!(stats.reordered, n_swaps as u64);
        prop_assert_eq!(stats.duplicates, n_dups as u64);
    }
}
