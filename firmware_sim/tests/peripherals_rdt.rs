//! The emulated Axia80 (RDT server) against the host's `RdtSource`, over real
//! UDP on 127.0.0.1. Waits are bounded by timeouts on socket readiness, never sleeps.
use std::net::UdpSocket;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use firmware_sim::plant::{RigSnapshot, SharedSnapshot};
use firmware_sim::serve::packet_loss::{PacketLoss, PacketLossConfig};
use firmware_sim::serve::rdt::{RdtServer, RdtServerConfig};
use psg_io::source::{flags, Source};
use psg_io::sources::rdt::{RdtRecord, RECORD_LEN};
use psg_io::sources::{RdtSource, RdtSourceConfig};

const TIMEOUT: Duration = Duration::from_secs(5);

fn snapshot(t_s: f64, force_n: [f64; 3], torque_nm: [f64; 3]) -> RigSnapshot {
    RigSnapshot {
        t_s,
        force_n,
        torque_nm,
        ..RigSnapshot::default()
    }
}

fn shared(s: RigSnapshot) -> SharedSnapshot {
    Arc::new(Mutex::new(s))
}

fn virtual_server(loss: PacketLossConfig, snap: &SharedSnapshot) -> RdtServer {
    let cfg = RdtServerConfig {
        port: 0,
        paced: false,
        loss,
        ..RdtServerConfig::default()
    };
    RdtServer::start(cfg, snap.clone()).unwrap()
}

/// Poll until `source` has taken in `packets` packets (or the timeout passes).
fn poll_until_packets(source: &mut RdtSource, packets: u64, now_ns: u64) {
    let deadline = Instant::now() + TIMEOUT;
    while source.stats().packets < packets && Instant::now() < deadline {
        source.wait(Duration::from_millis(100)).unwrap();
        source.poll(now_ns).unwrap();
    }
    assert_eq!(
        source.stats().packets,
        packets,
        "timed out waiting for packets"
    );
}

#[test]
fn virtual_time_records_reach_the_source_in_physical_units() {
    let snap = shared(snapshot(0.5, [1.5, -2.0, 12.25], [0.01, -0.2, 0.003]));
    let server = virtual_server(PacketLossConfig::default(), &snap);
    let mut cfg = RdtSourceConfig::new(server.addr());
    cfg.arrival_stamps = false; // a virtual clock: the reading is stamped with the poll time
    let mut source = RdtSource::open(cfg).unwrap();
    server.emit_for(&snap.lock().unwrap().clone());
    poll_until_packets(&mut source, 1, 7);
    let r = source.latest().unwrap();
    assert_eq!(r.host_ns, 7);
    assert_eq!(r.values, vec![1.5, -2.0, 12.25, 0.01, -0.2, 0.003]);
    assert_eq!(
        r.device_us,
        Some(500_000),
        "ft_sequence at the ADC rate gives the device time"
    );
    assert_eq!(r.flags, 0);
    assert_eq!(server.client(), Some(source.local_addr().unwrap()));
}

#[test]
fn overload_sets_status_bit_30_and_the_saturated_flag() {
    let mut s = snapshot(1.0, [600.0, 0.0, 0.0], [0.0; 3]);
    s.overload = true;
    let snap = shared(s.clone());
    let server = virtual_server(PacketLossConfig::default(), &snap);
    let mut source = RdtSource::open(RdtSourceConfig::new(server.addr())).unwrap();
    server.emit_for(&s);
    poll_until_packets(&mut source, 1, 0);
    assert_eq!(
        source.latest().unwrap().flags & flags::SATURATED,
        flags::SATURATED
    );
}

#[test]
fn bias_zeroes_the_force_and_later_loads_read_relative_to_it() {
    let s = snapshot(0.1, [5.0, -3.0, 10.0], [0.1, 0.2, 0.3]);
    let snap = shared(s.clone());
    let server = virtual_server(PacketLossConfig::default(), &snap);
    let mut source = RdtSource::open(RdtSourceConfig::new(server.addr())).unwrap();
    server.emit_for(&s);
    poll_until_packets(&mut source, 1, 0);
    assert_eq!(source.latest().unwrap().values[2], 10.0);

    source.bias().unwrap();
    server.emit_for(&s); // answers the bias request first, then streams
    poll_until_packets(&mut source, 2, 0);
    assert_eq!(source.latest().unwrap().values, vec![0.0; 6]);

    let heavier = snapshot(0.2, [6.0, -3.0, 10.0], [0.1, 0.2, 0.3]);
    *snap.lock().unwrap() = heavier.clone();
    server.emit_for(&heavier);
    poll_until_packets(&mut source, 3, 0);
    let v = &source.latest().unwrap().values;
    assert!(
        (v[0] - 1.0).abs() < 1e-9 && v[1..].iter().all(|x| x.abs() < 1e-9),
        "{v:?}"
    );
}

#[test]
fn udp_loss_shows_up_as_counted_sequence_gaps() {
    let loss = PacketLossConfig {
        rate: 0.2,
        seed: 11,
    };
    let snap = shared(snapshot(0.0, [1.0; 3], [0.0; 3]));
    let server = virtual_server(loss, &snap);
    let mut source = RdtSource::open(RdtSourceConfig::new(server.addr())).unwrap();
    let n = 400;
    for k in 0..n {
        server.emit_for(&snapshot(k as f64 * 0.01, [1.0; 3], [0.0; 3]));
        source.poll(k).unwrap();
    }
    let sent = server.stats().datagrams_sent;
    poll_until_packets(&mut source, sent, n);
    // The same seed replays the same drops: only those between the first and
    // the last delivered record are visible to the host as gaps.
    let mut replay = PacketLoss::new(loss).unwrap();
    let drops: Vec<bool> = (0..n).map(|_| replay.drop_next()).collect();
    let first = drops.iter().position(|d| !d).unwrap();
    let last = drops.iter().rposition(|d| !d).unwrap();
    let interior = drops[first..=last].iter().filter(|d| **d).count() as u64;
    assert_eq!(
        server.stats().datagrams_dropped,
        drops.iter().filter(|d| **d).count() as u64
    );
    assert!(interior > 40, "about 20 % of {n} dropped, got {interior}");
    assert_eq!(source.stats().gaps, interior);
    assert_eq!(source.stats().malformed, 0);
}

#[test]
fn the_latest_requester_wins() {
    let s = snapshot(0.0, [1.0; 3], [0.0; 3]);
    let snap = shared(s.clone());
    let server = virtual_server(PacketLossConfig::default(), &snap);
    let mut first = RdtSource::open(RdtSourceConfig::new(server.addr())).unwrap();
    server.emit_for(&s);
    poll_until_packets(&mut first, 1, 0);
    let mut second = RdtSource::open(RdtSourceConfig::new(server.addr())).unwrap();
    server.emit_for(&s);
    poll_until_packets(&mut second, 1, 0);
    assert_eq!(server.client(), Some(second.local_addr().unwrap()));
    assert!(
        !first.wait(Duration::from_millis(50)).unwrap(),
        "the first client no longer receives"
    );
}

#[test]
fn paced_server_streams_on_its_own_clock_and_stops_cleanly() {
    let snap = shared(snapshot(0.0, [2.0; 3], [0.0; 3]));
    let cfg = RdtServerConfig {
        port: 0,
        rate_hz: 500.0,
        ..RdtServerConfig::default()
    };
    let server = RdtServer::start(cfg, snap).unwrap();
    let mut source = RdtSource::open(RdtSourceConfig::new(server.addr())).unwrap();
    poll_until_packets_at_least(&mut source, 1);
    let t0 = Instant::now();
    poll_until_packets_at_least(&mut source, 101);
    let rate = 100.0 / t0.elapsed().as_secs_f64();
    // Loose bound for a loaded 2-core CI box; a receive timeout rounded to
    // scheduler ticks once capped this near 100 Hz.
    assert!(rate > 200.0, "500 Hz configured, measured {rate:.0} Hz");
    assert_eq!(source.latest().unwrap().values[0], 2.0);
    assert_eq!(source.stats().gaps, 0);
    let port = server.port();
    server.stop();
    // The port is free again once stop() returns.
    UdpSocket::bind(("127.0.0.1", port)).expect("port released by stop()");
}

fn poll_until_packets_at_least(source: &mut RdtSource, packets: u64) {
    let deadline = Instant::now() + TIMEOUT;
    while source.stats().packets < packets && Instant::now() < deadline {
        source.wait(Duration::from_millis(100)).unwrap();
        source.poll(0).unwrap();
    }
    assert!(
        source.stats().packets >= packets,
        "only {} packets",
        source.stats().packets
    );
}

#[test]
fn bad_requests_are_counted_and_change_nothing() {
    let snap = shared(snapshot(0.0, [1.0; 3], [0.0; 3]));
    let server = virtual_server(PacketLossConfig::default(), &snap);
    let rogue = UdpSocket::bind("127.0.0.1:0").unwrap();
    rogue
        .send_to(&[0x12, 0x34, 0x00, 0x02], server.addr())
        .unwrap(); // truncated
    rogue
        .send_to(&[0xAB, 0xCD, 0x00, 0x02, 0, 0, 0, 0], server.addr())
        .unwrap(); // bad header
    rogue
        .send_to(&[0x12, 0x34, 0x00, 0x09, 0, 0, 0, 0], server.addr())
        .unwrap(); // unknown command
    server.emit_for(&snapshot(0.0, [1.0; 3], [0.0; 3]));
    assert_eq!(server.stats().bad_requests, 3);
    assert_eq!(server.client(), None);
}

#[test]
fn malformed_datagrams_from_the_sensor_are_counted_never_trusted() {
    // A hand-driven "sensor" socket, so the test controls every datagram.
    let sensor = UdpSocket::bind("127.0.0.1:0").unwrap();
    sensor.set_read_timeout(Some(TIMEOUT)).unwrap();
    let mut source = RdtSource::open(RdtSourceConfig::new(sensor.local_addr().unwrap())).unwrap();
    let mut req = [0u8; 16];
    let (n, host) = sensor.recv_from(&mut req).unwrap();
    assert_eq!(
        &req[..n],
        &[0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0],
        "the real-time request"
    );
    let good = RdtRecord {
        rdt_sequence: 1,
        ft_sequence: 10,
        status: 0,
        counts: [1_000_000, 0, 0, 0, 0, 0],
    }
    .encode();
    sensor.send_to(&good[..RECORD_LEN - 1], host).unwrap();
    sensor
        .send_to(&[good.as_slice(), &[0]].concat(), host)
        .unwrap();
    sensor.send_to(&good, host).unwrap();
    poll_until_packets(&mut source, 1, 3);
    assert_eq!(source.stats().malformed, 2);
    assert_eq!(source.latest().unwrap().values[0], 1.0);
}

#[test]
fn open_source_builds_both_sources_from_urls() {
    let s = snapshot(0.0, [0.5, 0.0, 0.0], [0.0; 3]);
    let snap = shared(s.clone());
    let server = virtual_server(PacketLossConfig::default(), &snap);
    // cpf of 500000 counts/N reads the emulator's 1e6 counts/N as double the force.
    let mut source = psg_io::open_source(&format!("rdt://{}?cpf=500000", server.addr())).unwrap();
    assert_eq!((source.name(), source.channels().len()), ("loadcell", 6));
    server.emit_for(&s);
    let deadline = Instant::now() + TIMEOUT;
    while source.latest().is_none() && Instant::now() < deadline {
        source.poll(1).unwrap();
    }
    assert_eq!(source.latest().unwrap().values[0], 1.0);

    let mocap = psg_io::open_source("natnet://127.0.0.1:1510?models=2&markers=5").unwrap();
    assert_eq!((mocap.name(), mocap.channels().len()), ("mocap", 30));
    for bad in [
        "rdt://127.0.0.1?cfp=1",
        "rdt://127.0.0.1?cpf=-3",
        "natnet://127.0.0.1?markers=2.5",
        "natnet://",
    ] {
        let err = psg_io::open_source(bad)
            .err()
            .unwrap_or_else(|| panic!("{bad} must fail"));
        assert!(
            matches!(err, psg_io::source::SourceError::BadUrl { .. }),
            "{bad}: {err}"
        );
    }
}

#[test]
fn duplicated_and_reordered_records_are_counted_as_such_and_never_become_the_latest() {
    let sensor = UdpSocket::bind("127.0.0.1:0").unwrap();
    sensor.set_read_timeout(Some(TIMEOUT)).unwrap();
    let mut source = RdtSource::open(RdtSourceConfig::new(sensor.local_addr().unwrap())).unwrap();
    let mut req = [0u8; 16];
    let (_, host) = sensor.recv_from(&mut req).unwrap();
    // seq 2 twice, 4 before 3, then 5; the force (N) tells which record is the latest.
    for seq in [1u32, 2, 2, 4, 3, 5, 4] {
        let record = RdtRecord {
            rdt_sequence: seq,
            ft_sequence: 10 * seq,
            status: 0,
            counts: [1_000_000 * seq as i32, 0, 0, 0, 0, 0],
        };
        sensor.send_to(&record.encode(), host).unwrap();
    }
    poll_until_packets(&mut source, 7, 3);
    let s = source.stats();
    assert_eq!((s.gaps, s.duplicates, s.reordered), (0, 2, 1), "{s:?}");
    assert_eq!(
        source.latest().unwrap().values[0],
        5.0,
        "a late record is not the latest"
    );
}

#[test]
fn a_record_is_stamped_on_arrival_so_its_age_counts_the_delay_before_the_poll() {
    let sensor = UdpSocket::bind("127.0.0.1:0").unwrap();
    sensor.set_read_timeout(Some(TIMEOUT)).unwrap();
    let mut source = RdtSource::open(RdtSourceConfig::new(sensor.local_addr().unwrap())).unwrap();
    let mut req = [0u8; 16];
    let (_, host) = sensor.recv_from(&mut req).unwrap();
    let injected = Duration::from_millis(60);
    // The kernel switches receive stamping on asynchronously the first time a host asks
    // for it; a datagram that comes before is stamped when read (age ~0). So: the first
    // of a few tries may miss, never all of them; stamps are ordered and before each poll.
    let (mut ages, mut last) = (Vec::new(), 0);
    for seq in 1..=3u32 {
        let record = RdtRecord {
            rdt_sequence: seq,
            ft_sequence: seq,
            status: 0,
            counts: [0; 6],
        };
        let sent = psg_io::clock::monotonic_ns();
        sensor.send_to(&record.encode(), host).unwrap();
        assert!(source.wait(TIMEOUT).unwrap(), "the record is in the socket");
        std::thread::sleep(injected); // the injected delay before the sampler polls
        let now = psg_io::clock::monotonic_ns();
        source.poll(now).unwrap();
        let arrived = source.latest().expect("a reading").host_ns;
        assert!(arrived > last && arrived <= now, "ordered, before the poll");
        assert!(arrived + 1_000_000 >= sent, "not before it was sent");
        last = arrived;
        ages.push(now - arrived);
    }
    assert!(
        ages.iter().any(|&a| a >= injected.as_nanos() as u64),
        "ages {ages:?} ns, injected {injected:?}"
    );
}
