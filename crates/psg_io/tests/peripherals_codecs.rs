//! Golden vectors (written by tests/data/issue3_make_peripheral_vectors.py with
//! Python's `struct`, independent of these codecs) and no-panic properties of
//! the load-cell and mocap decoders.
use proptest::prelude::*;
use psg_io::sources::natnet::{msg, split_message, DataDescription, ModelDef, ServerInfo, Version};
use psg_io::sources::natnet_frame::{FrameOfData, LabeledMarker};
use psg_io::sources::netft_can::{
    encode_short, NetFtAssembler, NetFtCanError, NetFtScale, STATUS_RANGE_EXCEEDED,
};
use psg_io::sources::rdt::{decode_records, RdtCommand, RdtError, RdtRecord, RdtRequest, RdtScale};

fn data(name: &str) -> Vec<u8> {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn rdt_requests_match_the_golden_bytes() {
    for (file, command, count) in [
        ("issue3_rdt_request_realtime.bin", RdtCommand::RealTime, 0),
        ("issue3_rdt_request_bias.bin", RdtCommand::Bias, 0),
        (
            "issue3_rdt_request_buffered_100.bin",
            RdtCommand::Buffered,
            100,
        ),
    ] {
        let req = RdtRequest {
            command,
            sample_count: count,
        };
        assert_eq!(req.encode().to_vec(), data(file), "{file}");
        assert_eq!(RdtRequest::decode(&data(file)), Ok(req));
    }
}

#[test]
fn rdt_record_golden_decodes_to_physical_units_and_back() {
    let bytes = data("issue3_rdt_record.bin");
    let records = decode_records(&bytes).unwrap();
    assert_eq!(records.len(), 1);
    let r = records[0];
    assert_eq!((r.rdt_sequence, r.ft_sequence), (7, 123_456));
    assert!(r.overloaded());
    assert_eq!(
        RdtScale::default().to_wrench(&r.counts),
        [1.5, -2.25, 900.0, 0.001, -20.0, 0.0]
    );
    assert_eq!(r.encode().to_vec(), bytes);

    let buffered = decode_records(&data("issue3_rdt_buffered_3.bin")).unwrap();
    assert_eq!(
        buffered.iter().map(|r| r.rdt_sequence).collect::<Vec<_>>(),
        [1, 2, 3]
    );
    assert_eq!(buffered[2].counts, [2, -2, 4, 6, -8, 10]);
}

#[test]
fn rdt_truncated_and_padded_packets_are_rejected() {
    let bytes = data("issue3_rdt_record.bin");
    assert_eq!(
        decode_records(&bytes[..35]),
        Err(RdtError::RecordLength { len: 35 })
    );
    assert_eq!(decode_records(&[]), Err(RdtError::RecordLength { len: 0 }));
    let mut long = bytes.clone();
    long.push(0);
    assert_eq!(
        decode_records(&long),
        Err(RdtError::RecordLength { len: 37 })
    );
}

#[test]
fn natnet_serverinfo_golden() {
    let bytes = data("issue3_natnet_serverinfo.bin");
    let (id, payload) = split_message(&bytes).unwrap();
    assert_eq!(id, msg::SERVERINFO);
    let info = ServerInfo::decode_payload(payload).unwrap();
    assert_eq!(info.app_name, "psg firmware_sim (Motive emulator)");
    assert_eq!(
        (info.server_version, info.natnet_version),
        (Version([3, 1, 0, 0]), Version::V4_1)
    );
    assert_eq!(
        (info.high_res_clock_hz, info.data_port, info.multicast),
        (Some(1_000_000), Some(0), Some(false))
    );
    assert_eq!(info.encode_payload(), payload);
}

#[test]
fn natnet_modeldef_golden() {
    let bytes = data("issue3_natnet_modeldef.bin");
    let (id, payload) = split_message(&bytes).unwrap();
    assert_eq!(id, msg::MODELDEF);
    let def = ModelDef::decode_payload(payload, Version::V4_1).unwrap();
    assert_eq!(
        def.descriptions,
        [DataDescription::MarkerSet {
            name: "finger1".into(),
            marker_names: vec!["finger1_1".into(), "finger1_2".into()]
        }]
    );
    assert_eq!(def.encode_payload(), payload);
}

#[test]
fn natnet_frame_golden_decodes_every_field_and_re_encodes_identically() {
    let bytes = data("issue3_natnet_frame_v41.bin");
    let (id, payload) = split_message(&bytes).unwrap();
    assert_eq!(id, msg::FRAMEOFDATA);
    let f = FrameOfData::decode_payload(payload, Version::V4_1).unwrap();
    assert_eq!(f.frame_number, 1234);
    assert_eq!(f.marker_sets[0].name, "finger1");
    assert_eq!(f.marker_sets[0].positions, [[0.01, 0.02, 0.03], [0.0; 3]]);
    assert_eq!(f.rigid_bodies[0].id, 9);
    assert_eq!(f.rigid_bodies[0].orientation, [0.0, 0.0, 0.0, 1.0]);
    let [a, b]: [LabeledMarker; 2] = f.labeled_markers.clone().try_into().unwrap();
    assert_eq!((a.model_id(), a.marker_id(), a.occluded()), (1, 1, false));
    assert_eq!((b.model_id(), b.marker_id(), b.occluded()), (1, 2, true));
    assert_eq!(a.position, [0.01, 0.02, 0.03]);
    assert_eq!(f.suffix.timestamp, 10.25);
    assert_eq!(f.suffix.stamp_camera_mid_exposure, 10_250_000);
    assert_eq!(f.encode_payload(), payload);
}

#[test]
fn netft_can_golden_frames() {
    let text = String::from_utf8(data("issue3_netft_can_short.txt")).unwrap();
    let mut asm = NetFtAssembler::new(0x100);
    let mut got = None;
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let (id, hex) = line.split_once(' ').unwrap();
        let id = u32::from_str_radix(id, 16).unwrap();
        let bytes: Vec<u8> = (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
            .collect();
        got = asm.feed(id, &bytes).unwrap().or(got);
    }
    let s = got.expect("two frames make one sample");
    assert_eq!(s.counts, [100, -200, 3200, -4, 5, -6000]);
    assert_eq!((s.status, s.sample), (STATUS_RANGE_EXCEEDED, 65535));
    assert_eq!(
        NetFtScale::default().to_wrench(&s.counts),
        [3.125, -6.25, 100.0, -0.004, 0.005, -6.0]
    );
    // And the encoder writes the very same frames.
    let [(a, fa), (b, fb)] = encode_short(&s);
    let hex = |d: &[u8]| d.iter().map(|x| format!("{x:02X}")).collect::<String>();
    assert_eq!(
        format!("{:X} {}\n{:X} {}", 0x100 + a, hex(&fa), 0x100 + b, hex(&fb)),
        text.lines().skip(1).collect::<Vec<_>>().join("\n")
    );
}

#[test]
fn netft_can_gaps_come_from_the_sample_counter() {
    let mut asm = NetFtAssembler::new(0x100);
    for sample in [65534u16, 65535, 2] {
        let s = psg_io::sources::netft_can::NetFtSample {
            sample,
            ..Default::default()
        };
        for (offset, bytes) in encode_short(&s) {
            asm.feed(0x100 + offset, &bytes).unwrap();
        }
    }
    assert_eq!(asm.gaps, 2, "0 and 1 lost across the wrap");
    assert_eq!(
        asm.feed(0x106, &[0; 8]),
        Err(NetFtCanError::Unpaired { id: 0x106 })
    );
}

#[test]
fn netft_can_duplicates_and_late_answers_are_counted_not_yielded_not_gaps() {
    let mut asm = NetFtAssembler::new(0x100);
    let mut yielded = Vec::new();
    for sample in [7u16, 8, 8, 10, 9, 11] {
        let s = psg_io::sources::netft_can::NetFtSample {
            sample,
            ..Default::default()
        };
        for (offset, bytes) in encode_short(&s) {
            if let Some(got) = asm.feed(0x100 + offset, &bytes).unwrap() {
                yielded.push(got.sample);
            }
        }
    }
    assert_eq!(yielded, [7, 8, 10, 11]);
    assert_eq!((asm.gaps, asm.duplicates, asm.reordered), (0, 1, 1));
}

fn valid_frame() -> Vec<u8> {
    let bytes = data("issue3_natnet_frame_v41.bin");
    bytes[4..].to_vec()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic_any_decoder(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = RdtRequest::decode(&bytes);
        let _ = decode_records(&bytes);
        let _ = split_message(&bytes);
        let _ = ServerInfo::decode_payload(&bytes);
        let _ = ModelDef::decode_payload(&bytes, Version::V4_1);
        for v in [Version::new(3, 0), Version::new(4, 0), Version::V4_1] {
            let _ = FrameOfData::decode_payload(&bytes, v);
        }
        let mut asm = NetFtAssembler::new(0x100);
        for chunk in bytes.chunks(9) {
            let _ = asm.feed(0x100 + u32::from(chunk[0] % 8), &chunk[1..]);
        }
    }

    #[test]
    fn a_corrupted_frame_is_rejected_or_decodes_never_panics(pos in 0usize..244, value in any::<u8>(), cut in 0usize..245) {
        let mut bytes = valid_frame();
        let p = pos % bytes.len();
        bytes[p] = value;
        let _ = FrameOfData::decode_payload(&bytes, Version::V4_1);
        let whole = valid_frame();
        let cut = cut.min(whole.len());
        if cut < whole.len() {
            prop_assert!(FrameOfData::decode_payload(&whole[..cut], Version::V4_1).is_err());
        }
    }

    #[test]
    fn rdt_records_round_trip(seq in any::<u32>(), ft in any::<u32>(), status in any::<u32>(), counts in any::<[i32; 6]>()) {
        let r = RdtRecord { rdt_sequence: seq, ft_sequence: ft, status, counts };
        prop_assert_eq!(RdtRecord::decode(&r.encode()), Ok(r));
    }
}
