//! The emulated Motive (NatNet 4.1 server) against the host's `NatNetSource`,
//! over real unicast UDP on 127.0.0.1. Waits are bounded by timeouts, never sleeps.
use std::net::UdpSocket;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use firmware_sim::plant::{RigSnapshot, SharedSnapshot};
use firmware_sim::serve::natnet::{NatNetServer, NatNetServerConfig};
use firmware_sim::serve::packet_loss::{PacketLoss, PacketLossConfig};
use psg_io::source::{flags, Source};
use psg_io::sources::natnet::{
    encode_connect, encode_message, encode_request, msg, split_message, DataDescription,
    ServerInfo, Version,
};
use psg_io::sources::natnet_frame::{FrameOfData, LabeledMarker};
use psg_io::sources::{NatNetSource, NatNetSourceConfig};

const TIMEOUT: Duration = Duration::from_secs(5);

/// 30 markers, finger-major, with marker 7 (finger 1, index 6) occluded.
fn rig(t_s: f64) -> RigSnapshot {
    let markers_mm: Vec<[f64; 3]> = (0..30)
        .map(|k| [k as f64 + 0.5, -(k as f64), 100.0 + t_s])
        .collect();
    let mut marker_visible = vec![true; 30];
    marker_visible[6] = false;
    RigSnapshot {
        t_s,
        markers_mm,
        marker_visible,
        ..RigSnapshot::default()
    }
}

fn start(loss: PacketLossConfig, paced: bool) -> (NatNetServer, SharedSnapshot) {
    let snap: SharedSnapshot = Arc::new(Mutex::new(rig(0.0)));
    let cfg = NatNetServerConfig {
        port: 0,
        paced,
        loss,
        ..NatNetServerConfig::default()
    };
    (NatNetServer::start(cfg, snap.clone()).unwrap(), snap)
}

fn poll_until(source: &mut NatNetSource, now_ns: u64, done: impl Fn(&NatNetSource) -> bool) {
    let deadline = Instant::now() + TIMEOUT;
    while !done(source) && Instant::now() < deadline {
        source.wait(Duration::from_millis(100)).unwrap();
        source.poll(now_ns).unwrap();
    }
    assert!(done(source), "timed out; stats {:?}", source.stats());
}

#[test]
fn handshake_then_frames_carry_the_30_markers_in_mm_with_nan_when_occluded() {
    let (server, _snap) = start(PacketLossConfig::default(), false);
    let mut source = NatNetSource::open(NatNetSourceConfig::new(server.addr())).unwrap();
    server.emit_for(&rig(0.25)); // answers CONNECT (SERVERINFO), then streams a frame
    poll_until(&mut source, 1, |s| s.stats().packets == 1);
    server.emit_for(&rig(0.26)); // answers REQUEST_MODELDEF, then the next frame
    poll_until(&mut source, 2, |s| {
        s.stats().packets == 2 && s.model_def().is_some()
    });

    let info = source.server_info().unwrap();
    assert_eq!(info.natnet_version, Version::V4_1);
    assert_eq!(info.multicast, Some(false));
    let def = source.model_def().unwrap();
    assert_eq!(def.descriptions.len(), 3);
    assert!(
        matches!(&def.descriptions[2], DataDescription::MarkerSet { name, marker_names } if name == "finger3" && marker_names.len() == 10)
    );

    let r = source.latest().unwrap();
    assert_eq!(source.channels().len(), 90);
    assert_eq!(source.channels()[0], "f1_m01_x_mm");
    assert_eq!(r.values.len(), 90);
    for k in 0..30 {
        let got = &r.values[3 * k..3 * k + 3];
        if k == 6 {
            assert!(got.iter().all(|v| v.is_nan()), "occluded marker is NaN");
        } else {
            let want = [k as f64 + 0.5, -(k as f64), 100.26];
            for (g, w) in got.iter().zip(want) {
                assert!(
                    (g - w).abs() < 1e-3,
                    "marker {k}: {g} vs {w} (f32 metres on the wire)"
                );
            }
        }
    }
    assert_eq!(r.flags & flags::MISSING, flags::MISSING);
    assert_eq!(r.device_us, Some(260_000), "mid-exposure stamp at 1 MHz");
    assert_eq!(source.stats().gaps, 0);
    assert_eq!(source.stats().malformed, 0);
}

#[test]
fn udp_frame_loss_shows_up_as_frame_number_gaps() {
    let (server, _snap) = start(
        PacketLossConfig {
            rate: 0.25,
            seed: 3,
        },
        false,
    );
    let mut source = NatNetSource::open(NatNetSourceConfig::new(server.addr())).unwrap();
    for k in 0..300u64 {
        server.emit_for(&rig(k as f64 / 120.0));
        source.poll(k).unwrap();
    }
    let sent = server.stats().frames_sent;
    poll_until(&mut source, 300, |s| s.stats().packets == sent);
    assert_eq!(server.stats().frames, 300);
    // The same seed replays the same drops; those before the first or after the
    // last delivered frame are invisible to any client.
    let mut replay = PacketLoss::new(PacketLossConfig {
        rate: 0.25,
        seed: 3,
    })
    .unwrap();
    let drops: Vec<bool> = (0..300).map(|_| replay.drop_next()).collect();
    assert_eq!(
        server.stats().frames_dropped,
        drops.iter().filter(|d| **d).count() as u64
    );
    let (first, last) = (
        drops.iter().position(|d| !d).unwrap(),
        drops.iter().rposition(|d| !d).unwrap(),
    );
    let interior = drops[first..=last].iter().filter(|d| **d).count() as u64;
    assert!(interior > 40, "{interior}");
    assert_eq!(source.stats().gaps, interior);
}

#[test]
fn the_server_stops_streaming_when_keepalives_stop() {
    let (server, _snap) = start(PacketLossConfig::default(), false);
    let mut source = NatNetSource::open(NatNetSourceConfig::new(server.addr())).unwrap();
    // 10 s of virtual time at 120 Hz, the source polled (and keeping alive) every frame.
    for k in 0..1200u64 {
        let t = k as f64 / 120.0;
        server.emit_for(&rig(t));
        source.poll((t * 1e9) as u64).unwrap();
    }
    assert!(server.client().is_some(), "keep-alives held the stream");
    // The host goes quiet: after the 5 s timeout the server forgets it.
    let before = server.stats().frames;
    for k in 1200..2000u64 {
        server.emit_for(&rig(k as f64 / 120.0));
    }
    assert!(server.client().is_none());
    let streamed = server.stats().frames - before;
    // The last keep-alive went out up to 0.5 s before the host went quiet: 4.5-5 s more at 120 Hz.
    assert!(
        (535..=605).contains(&streamed),
        "got {streamed} more frames"
    );
}

#[test]
fn paced_server_streams_at_120_hz_and_stops_cleanly() {
    let (server, _snap) = start(PacketLossConfig::default(), true);
    let mut source = NatNetSource::open(NatNetSourceConfig::new(server.addr())).unwrap();
    let t0 = Instant::now();
    poll_until(&mut source, 0, |s| s.stats().packets >= 24);
    let rate = 23.0 / t0.elapsed().as_secs_f64();
    assert!(rate < 200.0, "paced near 120 Hz, measured {rate:.0} Hz");
    let port = server.port();
    server.stop();
    UdpSocket::bind(("127.0.0.1", port)).expect("port released by stop()");
}

#[test]
fn a_plain_sdk_style_client_gets_serverinfo_modeldef_and_a_requested_frame() {
    let (server, snap) = start(PacketLossConfig::default(), true);
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client.set_read_timeout(Some(TIMEOUT)).unwrap();
    let mut buf = vec![0u8; 65536];
    client
        .send_to(&encode_connect(Version::V4_1), server.addr())
        .unwrap();
    let n = client.recv(&mut buf).unwrap();
    let (id, payload) = split_message(&buf[..n]).unwrap();
    assert_eq!(id, msg::SERVERINFO);
    assert_eq!(
        ServerInfo::decode_payload(payload).unwrap().natnet_version,
        Version::V4_1
    );
    // Frames and the MODELDEF answer now share the socket: read until both came.
    client
        .send_to(&encode_request(msg::REQUEST_MODELDEF), server.addr())
        .unwrap();
    *snap.lock().unwrap() = rig(3.0);
    let (mut got_def, mut got_frame) = (false, false);
    let deadline = Instant::now() + TIMEOUT;
    while !(got_def && got_frame) && Instant::now() < deadline {
        let n = client.recv(&mut buf).unwrap();
        let (id, payload) = split_message(&buf[..n]).unwrap();
        match id {
            msg::MODELDEF => got_def = true,
            msg::FRAMEOFDATA => {
                let f = FrameOfData::decode_payload(payload, Version::V4_1).unwrap();
                assert_eq!(f.labeled_markers.len(), 30);
                got_frame = true;
            }
            other => panic!("unexpected message {other}"),
        }
    }
    assert!(got_def && got_frame);
    client
        .send_to(&encode_request(msg::DISCONNECT), server.addr())
        .unwrap();
}

#[test]
fn malformed_client_datagrams_are_counted() {
    let (server, _snap) = start(PacketLossConfig::default(), false);
    let rogue = UdpSocket::bind("127.0.0.1:0").unwrap();
    rogue.send_to(&[7], server.addr()).unwrap(); // truncated header
    rogue.send_to(&[4, 0, 200, 0, 1], server.addr()).unwrap(); // payload size lies
    rogue
        .send_to(&encode_message(55, &[]).unwrap(), server.addr())
        .unwrap(); // unknown id
    server.emit_for(&rig(0.0));
    assert_eq!(server.stats().bad_requests, 3);
    assert_eq!(server.client(), None);
}

#[test]
fn malformed_datagrams_from_the_server_are_counted_never_trusted() {
    let fake = UdpSocket::bind("127.0.0.1:0").unwrap();
    fake.set_read_timeout(Some(TIMEOUT)).unwrap();
    let mut cfg = NatNetSourceConfig::new(fake.local_addr().unwrap());
    cfg.arrival_stamps = false; // polled on a made-up clock (9 ns): stamped with the poll time
    let mut source = NatNetSource::open(cfg).unwrap();
    let mut buf = [0u8; 1024];
    let (_, host) = fake.recv_from(&mut buf).unwrap(); // CONNECT
    let frame = firmware_sim_frame();
    let packet = encode_message(msg::FRAMEOFDATA, &frame.encode_payload()).unwrap();
    fake.send_to(&packet[..packet.len() - 3], host).unwrap(); // truncated: header size lies
    let mut short = encode_message(msg::FRAMEOFDATA, &frame.encode_payload()[..40]).unwrap();
    fake.send_to(&short, host).unwrap(); // consistent header, truncated frame
    short.truncate(2);
    fake.send_to(&short, host).unwrap(); // no header
    fake.send_to(&packet, host).unwrap();
    poll_until(&mut source, 9, |s| s.stats().packets == 1);
    assert_eq!(source.stats().malformed, 3);
    assert!(source.last_error().is_some());
    assert_eq!(source.latest().unwrap().host_ns, 9);
}

fn firmware_sim_frame() -> FrameOfData {
    FrameOfData {
        frame_number: 5,
        labeled_markers: vec![LabeledMarker {
            id: (1 << 16) | 1,
            position: [0.001, 0.002, 0.003],
            ..Default::default()
        }],
        ..FrameOfData::default()
    }
}

#[test]
fn duplicated_and_reordered_frames_are_counted_as_such_and_never_become_the_latest() {
    let fake = UdpSocket::bind("127.0.0.1:0").unwrap();
    fake.set_read_timeout(Some(TIMEOUT)).unwrap();
    let mut source =
        NatNetSource::open(NatNetSourceConfig::new(fake.local_addr().unwrap())).unwrap();
    let mut buf = [0u8; 1024];
    let (_, host) = fake.recv_from(&mut buf).unwrap(); // CONNECT
    for number in [5u32, 6, 6, 8, 7, 9] {
        let mut frame = firmware_sim_frame();
        frame.frame_number = number;
        frame.labeled_markers[0].position[0] = number as f32 / 1000.0; // x in mm = frame number
        let packet = encode_message(msg::FRAMEOFDATA, &frame.encode_payload()).unwrap();
        fake.send_to(&packet, host).unwrap();
    }
    poll_until(&mut source, 9, |s| s.stats().packets == 6);
    let s = source.stats();
    assert_eq!((s.gaps, s.duplicates, s.reordered), (0, 1, 1), "{s:?}");
    assert!((source.latest().unwrap().values[0] - 9.0).abs() < 1e-3);
}

#[test]
fn a_frame_is_stamped_on_arrival_so_its_age_counts_the_delay_before_the_poll() {
    let fake = UdpSocket::bind("127.0.0.1:0").unwrap();
    fake.set_read_timeout(Some(TIMEOUT)).unwrap();
    let mut source =
        NatNetSource::open(NatNetSourceConfig::new(fake.local_addr().unwrap())).unwrap();
    let mut buf = [0u8; 1024];
    let (_, host) = fake.recv_from(&mut buf).unwrap(); // CONNECT
    let injected = Duration::from_millis(60);
    // The kernel switches receive stamping on asynchronously the first time a host asks
    // for it; a datagram that comes before is stamped when read (age ~0). So: the first
    // of a few tries may miss, never all of them, and every stamp lies before its poll.
    let mut ages = Vec::new();
    for number in 1..=3u32 {
        let mut frame = firmware_sim_frame();
        frame.frame_number = number;
        let packet = encode_message(msg::FRAMEOFDATA, &frame.encode_payload()).unwrap();
        fake.send_to(&packet, host).unwrap();
        assert!(source.wait(TIMEOUT).unwrap(), "the frame is in the socket");
        std::thread::sleep(injected); // the injected delay before the sampler polls
        let now = psg_io::clock::monotonic_ns();
        source.poll(now).unwrap();
        let arrived = source.latest().expect("a reading").host_ns;
        assert!(arrived <= now);
        ages.push(now - arrived);
    }
    assert!(
        ages.iter().any(|&a| a >= injected.as_nanos() as u64),
        "ages {ages:?} ns, injected {injected:?}"
    );
}
