//! The receiver rules of docs/protocol.md, one by one, with the typed error each gives.
mod common;

use psg_io::codec::{DecodeEvent, StreamDecoder};
use psg_io::error::FrameError;
use psg_io::protocol::*;

/// COBS-encodes hand-made raw bytes (with a correct CRC appended when `crc`).
fn wire_of(raw_body: &[u8], crc: bool) -> Vec<u8> {
    let mut raw = raw_body.to_vec();
    if crc {
        raw.extend_from_slice(&crc16(raw_body).to_le_bytes());
    }
    let mut out = Vec::new();
    corncobs::encode(&raw, &mut out);
    out
}

fn header(version: u8, t: u8, seq: u16) -> Vec<u8> {
    let mut h = vec![version, t];
    h.extend_from_slice(&seq.to_le_bytes());
    h.extend_from_slice(&777u32.to_le_bytes());
    h
}

fn events(stream: &[u8]) -> (Vec<DecodeEvent>, psg_io::codec::DecoderStats) {
    let mut dec = StreamDecoder::new();
    let mut ev = Vec::new();
    dec.feed_events(stream, |e| ev.push(e));
    (ev, dec.stats())
}

fn only_error(stream: &[u8]) -> (FrameError, Option<Header>) {
    let (ev, _) = events(stream);
    match ev.as_slice() {
        [DecodeEvent::Rejected { error, header }] => (*error, *header),
        other => panic!("expected one rejection, got {other:?}"),
    }
}

#[test]
fn bad_version_is_malformed_but_keeps_the_header_for_a_nack() {
    let (err, h) = only_error(&wire_of(&header(2, 0x05, 41), true));
    assert_eq!(err, FrameError::Version(2));
    assert_eq!(err.nack_code(), Some(NackCode::BadVersion));
    assert_eq!(h.map(|h| (h.seq, h.msg_type)), Some((41, 0x05)));
    let (_, s) = events(&wire_of(&header(2, 0x05, 41), true));
    assert_eq!((s.malformed, s.crc_errors, s.frames), (1, 0, 0));
}

#[test]
fn unknown_type_and_bad_payload_length_are_typed() {
    assert_eq!(
        only_error(&wire_of(&header(1, 0x07, 1), true)).0,
        FrameError::UnknownType(0x07)
    );
    let mut start_short = header(1, 0x02, 1);
    start_short.push(10); // START needs 2 payload bytes
    let (err, h) = only_error(&wire_of(&start_short, true));
    assert_eq!(
        err,
        FrameError::PayloadLength {
            msg_type: MsgType::Start,
            len: 1
        }
    );
    assert_eq!(err.nack_code(), Some(NackCode::BadLength));
    assert!(h.is_some());
    let mut odd_duty = header(1, 0x04, 1);
    odd_duty.extend_from_slice(&[1, 2, 3]);
    assert_eq!(
        only_error(&wire_of(&odd_duty, true)).0,
        FrameError::PayloadLength {
            msg_type: MsgType::SetDuty,
            len: 3
        }
    );
    let no_duty = header(1, 0x04, 1);
    assert_eq!(
        only_error(&wire_of(&no_duty, true)).0,
        FrameError::PayloadLength {
            msg_type: MsgType::SetDuty,
            len: 0
        }
    );
}

#[test]
fn sample_channel_count_must_match_its_length() {
    let mut s = header(1, 0x82, 1);
    s.extend_from_slice(&[2, 0, 0, 0]); // says 2 channels
    s.extend_from_slice(&[0u8; 24]); // but carries 3
    assert_eq!(
        only_error(&wire_of(&s, true)).0,
        FrameError::InvalidField {
            msg_type: MsgType::Sample,
            field: "n_channels",
            value: 2
        }
    );
}

#[test]
fn unknown_nack_and_fault_codes_are_invalid_fields() {
    let mut n = header(1, 0x84, 1);
    n.extend_from_slice(&[1, 0, 4, 9]);
    assert_eq!(
        only_error(&wire_of(&n, true)).0,
        FrameError::InvalidField {
            msg_type: MsgType::Nack,
            field: "error",
            value: 9
        }
    );
    let mut f = header(1, 0x85, 1);
    f.extend_from_slice(&[0, 0xFF, 0, 0]);
    assert_eq!(
        only_error(&wire_of(&f, true)).0,
        FrameError::InvalidField {
            msg_type: MsgType::Fault,
            field: "code",
            value: 0
        }
    );
}

#[test]
fn crc_mismatch_reports_both_values_and_no_header() {
    let mut raw = header(1, 0x05, 3);
    let good = crc16(&raw);
    raw.extend_from_slice(&(good ^ 0x0100).to_le_bytes());
    let (err, h) = only_error(&wire_of(&raw, false));
    assert_eq!(
        err,
        FrameError::Crc {
            expected: good,
            found: good ^ 0x0100
        }
    );
    assert_eq!(h, None);
    let (_, s) = events(&wire_of(&raw, false));
    assert_eq!((s.crc_errors, s.malformed), (1, 0));
}

#[test]
fn too_short_and_bad_cobs_are_malformed() {
    assert_eq!(
        only_error(&wire_of(&[1, 5, 0, 0, 0, 0, 0], true)).0,
        FrameError::TooShort { len: 9 }
    );
    // A code byte that points past the end of the frame.
    assert_eq!(only_error(&[0x09, 1, 2, 0]).0, FrameError::Cobs);
}

#[test]
fn overlong_run_is_discarded_then_the_decoder_resyncs() {
    let mut stream = vec![0x11u8; 200]; // no delimiter for 200 bytes
    stream.push(0);
    let good = Frame::new(5, 6, Message::Vent);
    good.encode(&mut stream);
    let (ev, s) = events(&stream);
    assert!(matches!(
        ev[0],
        DecodeEvent::Rejected {
            error: FrameError::TooLong { .. },
            header: None
        }
    ));
    assert_eq!(ev[1], DecodeEvent::Frame(good));
    assert_eq!(
        (s.malformed, s.frames, s.bytes),
        (1, 1, stream.len() as u64)
    );
}

#[test]
fn empty_frames_between_delimiters_are_skipped_silently() {
    let mut stream = vec![0, 0, 0];
    Frame::new(1, 2, Message::Stop).encode(&mut stream);
    stream.extend_from_slice(&[0, 0]);
    let (ev, s) = events(&stream);
    assert_eq!(ev.len(), 1);
    assert_eq!((s.frames, s.malformed, s.crc_errors), (1, 0, 0));
}

#[test]
fn a_frame_split_across_chunks_waits_for_its_delimiter() {
    let wire = Frame::new(9, 10, Message::Start { rate_hz: 100 }).to_wire();
    let mut dec = StreamDecoder::new();
    let mut got = Vec::new();
    dec.feed(&wire[..5], |f| got.push(f));
    assert!(got.is_empty());
    assert_eq!(dec.pending_len(), 5);
    dec.feed(&wire[5..], |f| got.push(f));
    assert_eq!(
        got,
        vec![Frame::new(9, 10, Message::Start { rate_hz: 100 })]
    );
    assert_eq!(dec.pending_len(), 0);
}

#[test]
fn duties_reject_zero_or_more_than_six_channels() {
    assert!(Duties::new(&[]).is_err());
    assert!(Duties::new(&[1; 7]).is_err());
    assert_eq!(Duties::new(&[1, 2]).unwrap().as_slice(), &[1, 2]);
}

#[test]
fn info_converts_counts_to_volts() {
    let info = Info {
        adc_bits: 12,
        adc_vref_mv: 5000,
        supply_divider_milli: 2000,
        ..common::test_info()
    };
    assert!((info.counts_to_volts(4095) - 5.0).abs() < 1e-12);
    assert!((info.supply_volts(2048) - 5.0012).abs() < 1e-3);
    assert_eq!(info.adc_max_counts(), 4095);
}
