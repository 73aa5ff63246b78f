//! Long fuzz runs of every decoder the bridge feeds from the outside world:
//! the PSoC stream decoder, RDT, NatNet and the Net F/T CAN assembler.
//!
//! Each target draws `PSG_FUZZ_CASES` inputs (default 20,000, so the normal
//! test run stays quick; 10^7 for a real run, see docs/protocol.md §6) from a
//! seeded generator: a quarter arbitrary bytes, the rest mutations of valid
//! packets (byte flips, interesting values, inserts, deletes, truncations),
//! so the decoders are driven past their first length checks. The decoders
//! must never panic, and what they accept must be self-consistent.
//!
//! Inputs that once broke a decoder are kept in `tests/data/fuzz_regressions.txt`
//! and replayed by every run.
//!
//! ```text
//! PSG_FUZZ_CASES=10000000 cargo test -p psg_io --release --test fuzz -- --nocapture --test-threads=1
//! ```
use std::time::Instant;

use psg_io::codec::{DecodeEvent, StreamDecoder};
use psg_io::protocol::{encode_raw_parts, Frame, Message, MAX_PAYLOAD};
use psg_io::sources::natnet::{split_message, ModelDef, ServerInfo, Version};
use psg_io::sources::natnet_frame::FrameOfData;
use psg_io::sources::netft_can::{encode_short, NetFtAssembler, NetFtSample};
use psg_io::sources::rdt::{decode_records, RdtRecord, RdtRequest, RECORD_LEN};

/// SplitMix64: a small, fast, seeded generator (no dependency, same draws everywhere).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn byte(&mut self) -> u8 {
        self.next() as u8
    }
    fn fill(&mut self, out: &mut Vec<u8>, n: usize) {
        out.extend((0..n).map(|_| self.byte()));
    }
}

fn cases() -> u64 {
    std::env::var("PSG_FUZZ_CASES")
        .ok()
        .and_then(|v| v.replace('_', "").parse().ok())
        .unwrap_or(20_000)
}

/// Values that sit on the edges decoders get wrong (counts, lengths, signs).
const INTERESTING: [u32; 10] = [
    0,
    1,
    2,
    0x7F,
    0x80,
    0xFF,
    0x7FFF,
    0xFFFF,
    0x7FFF_FFFF,
    0xFFFF_FFFF,
];

/// Replace `out` with a fresh input: arbitrary bytes, or a mutated seed.
fn input(rng: &mut Rng, seeds: &[Vec<u8>], max_len: usize, out: &mut Vec<u8>) {
    out.clear();
    if seeds.is_empty() || rng.below(4) == 0 {
        let n = rng.below(max_len + 1);
        rng.fill(out, n);
        return;
    }
    out.extend_from_slice(&seeds[rng.below(seeds.len())]);
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(out.len() + 1);
        match rng.below(7) {
            0 if at < out.len() => out[at] ^= 1 << rng.below(8),
            1 if at < out.len() => out[at] = rng.byte(),
            2 if at + 4 <= out.len() => {
                let v = INTERESTING[rng.below(INTERESTING.len())];
                let bytes = if rng.below(2) == 0 {
                    v.to_le_bytes()
                } else {
                    v.to_be_bytes()
                };
                out[at..at + 4].copy_from_slice(&bytes);
            }
            3 => out.insert(at, rng.byte()),
            4 if at < out.len() => {
                out.remove(at);
            }
            5 => out.truncate(at),
            _ => {
                let end = (at + rng.below(16)).min(out.len());
                let chunk = out[at..end].to_vec();
                out.splice(at..at, chunk);
            }
        }
    }
    out.truncate(max_len);
}

/// Run `target` on `cases()` inputs and report the count and time.
fn run(name: &str, seed: u64, mut target: impl FnMut(&mut Rng)) {
    let n = cases();
    let mut rng = Rng(seed);
    let t0 = Instant::now();
    for _ in 0..n {
        target(&mut rng);
    }
    let s = t0.elapsed().as_secs_f64();
    eprintln!(
        "fuzz {name}: {n} inputs in {s:.1} s ({:.2} M/s), no panic",
        n as f64 / s / 1e6
    );
}

// --- PSoC stream decoder -----------------------------------------------------

fn psoc_seeds() -> Vec<Vec<u8>> {
    let golden = include_str!("data/golden_v1.txt");
    golden
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_once(' ').map(|(_, hex)| hex.trim()))
        .filter_map(|hex| from_hex(hex).ok())
        .chain([
            Frame::new(7, 100, Message::Heartbeat).to_wire(),
            Frame::new(65535, u32::MAX, Message::Vent).to_wire(),
        ])
        .collect()
}

/// One stream of 1-4 pieces: arbitrary or mutated wire bytes, or CRC-valid
/// frames with any version, type and payload (so the payload rules run).
fn psoc_input(rng: &mut Rng, seeds: &[Vec<u8>], piece: &mut Vec<u8>, stream: &mut Vec<u8>) {
    stream.clear();
    for _ in 0..1 + rng.below(4) {
        if rng.below(3) == 0 {
            let version = if rng.below(8) == 0 { rng.byte() } else { 1 };
            const TYPES: [u8; 11] = [1, 2, 3, 4, 5, 6, 0x81, 0x82, 0x83, 0x84, 0x85];
            let msg_type = if rng.below(8) == 0 {
                rng.byte()
            } else {
                TYPES[rng.below(TYPES.len())]
            };
            piece.clear();
            let n = rng.below(MAX_PAYLOAD + 1);
            rng.fill(piece, n);
            if msg_type == 0x82 && !piece.is_empty() && rng.below(2) == 0 {
                piece[0] = rng.below(7) as u8; // a plausible channel count
            }
            let (seq, t_us) = (rng.next() as u16, rng.next() as u32);
            encode_raw_parts(version, msg_type, seq, t_us, piece, stream).unwrap();
        } else {
            input(rng, seeds, 200, piece);
            stream.extend_from_slice(piece);
        }
    }
}

fn psoc_target(rng: &mut Rng, seeds: &[Vec<u8>], piece: &mut Vec<u8>, stream: &mut Vec<u8>) {
    psoc_input(rng, seeds, piece, stream);
    let mut dec = StreamDecoder::new();
    let mut frames = Vec::new();
    let mut rest = &stream[..];
    while !rest.is_empty() {
        let (chunk, tail) = rest.split_at(1 + rng.below(rest.len()));
        dec.feed_events(chunk, |ev| {
            if let DecodeEvent::Frame(f) = ev {
                frames.push(f)
            }
        });
        rest = tail;
    }
    let s = dec.stats();
    assert_eq!(s.bytes, stream.len() as u64);
    assert_eq!(s.frames, frames.len() as u64);
    for f in frames {
        assert_eq!(
            Frame::from_wire(&f.to_wire()),
            Ok(f),
            "accepted frames round-trip"
        );
    }
    let _ = Frame::from_raw(stream); // the raw parser on its own, unframed
}

#[test]
fn fuzz_psoc_stream_decoder() {
    let seeds = psoc_seeds();
    assert!(seeds.len() >= 5, "golden vectors as seeds");
    let (mut piece, mut stream) = (Vec::new(), Vec::new());
    run("psoc", 0x5053_4701, |rng| {
        psoc_target(rng, &seeds, &mut piece, &mut stream)
    });
}

// --- RDT -----------------------------------------------------------------------

fn rdt_target(bytes: &[u8]) {
    if let Ok(records) = decode_records(bytes) {
        assert_eq!(records.len() * RECORD_LEN, bytes.len());
        let again: Vec<u8> = records.iter().flat_map(RdtRecord::encode).collect();
        assert_eq!(again, bytes, "accepted records re-encode to the same bytes");
    }
    if let Ok(req) = RdtRequest::decode(bytes) {
        assert_eq!(req.encode()[..], bytes[..]);
    }
}

#[test]
fn fuzz_rdt() {
    let record = RdtRecord {
        rdt_sequence: 1,
        ft_sequence: 2,
        status: 0,
        counts: [5_000_000, -1, 0, 1, i32::MAX, i32::MIN],
    }
    .encode()
    .to_vec();
    let seeds = vec![
        record.clone(),
        [record.clone(), record.clone(), record].concat(),
        vec![0x12, 0x34, 0x00, 0x42, 0, 0, 0, 0],
    ];
    let mut buf = Vec::new();
    run("rdt", 0x5053_4702, |rng| {
        input(rng, &seeds, 4 * RECORD_LEN + 8, &mut buf);
        rdt_target(&buf);
    });
}

// --- NatNet --------------------------------------------------------------------

const NATNET_VERSIONS: [Version; 5] = [
    Version([2, 9, 0, 0]),
    Version([3, 0, 0, 0]),
    Version([4, 0, 0, 0]),
    Version::V4_1,
    Version([4, 2, 0, 0]),
];

fn natnet_target(packet: &[u8], version: Version) {
    let payload = match split_message(packet) {
        Ok((_, payload)) => payload,
        Err(_) => packet.get(4..).unwrap_or(&[]),
    };
    let _ = ServerInfo::decode_payload(payload);
    let _ = ModelDef::decode_payload(payload, version);
    if let Ok(frame) = FrameOfData::decode_payload(payload, version) {
        if version == Version::V4_1 {
            // What 4.1 accepted, 4.1 writes back in a form it accepts again, to the
            // same bytes (compared as bytes: a NaN coordinate is not equal to itself).
            let bytes = frame.encode_payload();
            let again =
                FrameOfData::decode_payload(&bytes, version).expect("re-encoded frame decodes");
            assert_eq!(again.encode_payload(), bytes);
        }
    }
}

#[test]
fn fuzz_natnet() {
    let seeds: Vec<Vec<u8>> = [
        &include_bytes!("data/issue3_natnet_frame_v41.bin")[..],
        &include_bytes!("data/issue3_natnet_modeldef.bin")[..],
        &include_bytes!("data/issue3_natnet_serverinfo.bin")[..],
    ]
    .iter()
    .map(|b| b.to_vec())
    .collect();
    let mut buf = Vec::new();
    run("natnet", 0x5053_4703, |rng| {
        input(rng, &seeds, 1500, &mut buf);
        let version = NATNET_VERSIONS[rng.below(NATNET_VERSIONS.len())];
        natnet_target(&buf, version);
    });
}

// --- Net F/T CAN ---------------------------------------------------------------

/// A run of CAN frames `(id, data)` from the bytes: each frame takes an id byte,
/// a length byte (0..=9: CAN allows 8, the decoder must cope with any) and data.
fn can_target(bytes: &[u8]) {
    let mut asm = NetFtAssembler::new(0x100);
    let mut rest = bytes;
    let mut yielded = 0u64;
    while let [id, len, tail @ ..] = rest {
        let n = usize::from(*len % 10).min(tail.len());
        let (data, next) = tail.split_at(n);
        if let Ok(Some(_)) = asm.feed(0x100 + u32::from(*id % 9), data) {
            yielded += 1;
        }
        rest = next;
    }
    assert!(yielded <= bytes.len() as u64 / 10 + 1);
}

#[test]
fn fuzz_netft_can() {
    let mut seed = Vec::new();
    for sample in [1u16, 2, 2, 4, 3, 65535] {
        let s = NetFtSample {
            counts: [1, -2, 3, -4, 5, -6],
            status: 0,
            sample,
        };
        for (offset, data) in encode_short(&s) {
            seed.extend([offset as u8, 8]);
            seed.extend(data);
        }
    }
    let seeds = vec![seed];
    let mut buf = Vec::new();
    run("netft_can", 0x5053_4704, |rng| {
        input(rng, &seeds, 200, &mut buf);
        can_target(&buf);
    });
}

// --- Recorded crashes ------------------------------------------------------------

fn from_hex(hex: &str) -> Result<Vec<u8>, String> {
    let hex: String = hex.chars().filter(|c| !c.is_whitespace()).collect();
    if hex.len() % 2 != 0 {
        return Err(format!("odd hex length {}", hex.len()));
    }
    (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).map_err(|e| e.to_string()))
        .collect()
}

/// Every vector in `fuzz_regressions.txt` (`TARGET HEX`, `#` comments) through its target.
#[test]
fn recorded_fuzz_inputs_still_decode_without_panicking() {
    let text = include_str!("data/fuzz_regressions.txt");
    let mut replayed = 0;
    for line in text.lines().map(str::trim) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (target, hex) = line.split_once(' ').expect("TARGET HEX");
        let bytes = from_hex(hex).unwrap();
        match target {
            "psoc" => {
                let mut dec = StreamDecoder::new();
                dec.feed(&bytes, |_| {});
                let _ = Frame::from_raw(&bytes);
            }
            "rdt" => rdt_target(&bytes),
            "natnet" => NATNET_VERSIONS
                .iter()
                .for_each(|&v| natnet_target(&bytes, v)),
            "netft_can" => can_target(&bytes),
            other => panic!("unknown fuzz target {other:?}"),
        }
        replayed += 1;
    }
    assert!(replayed > 0);
}
