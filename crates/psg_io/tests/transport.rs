//! Real OS transports: a pty through the serialport crate (>= 4.9 opens
//! ptys; 4.7 could not), TCP on 127.0.0.1, and what an unplug looks like.
mod common;

use std::net::TcpListener;
use std::os::fd::OwnedFd;
use std::time::{Duration, Instant};

use common::spawn_device;
use psg_io::clock::MonotonicClock;
use psg_io::protocol::Message;
use psg_io::psoc::{PsocConfig, PsocLink};
use psg_io::source::Source;
use psg_io::transport::{self, FdTransport, Transport, TransportError};

/// A pty pair: (master fd for the device side, slave path for the host).
fn pty() -> (OwnedFd, String) {
    let pair = nix::pty::openpty(None, None).expect("openpty");
    let path = nix::unistd::ttyname(&pair.slave)
        .expect("ttyname")
        .display()
        .to_string();
    // Keep the slave open until the host has opened its own handle, so the
    // master never sees a hang-up in between; then let it go.
    std::mem::forget(pair.slave);
    (pair.master, path)
}

#[test]
fn pty_round_trip_through_the_serial_transport() {
    let (master, path) = pty();
    let (stop, thread) = spawn_device(Box::new(FdTransport::new(master, "pty-master")), |_| {});
    let clock = MonotonicClock;
    let mut link =
        PsocLink::open(&path, PsocConfig::default(), &clock).expect("open the pty like a ttyACM");
    assert_eq!(link.info().serial, 4242);
    link.start_stream(100, &clock).unwrap();
    link.set_duty(&[0.1, 0.2, 0.3], 0).unwrap();
    let deadline = Instant::now() + Duration::from_secs(3);
    while !link.latest().is_some_and(|r| r.values[2] > 140.0) {
        assert!(
            Instant::now() < deadline,
            "no samples with the new duty over the pty"
        );
        let _ = link.poll(0);
    }
    link.shutdown(0);
    stop.send(()).unwrap();
    let device = thread.join().unwrap();
    assert!(device.received.contains(&Message::SetDuty(
        psg_io::protocol::Duties::new(&[6554, 13107, 19661]).unwrap()
    )));
    assert_eq!(link.stats().crc_errors, 0);
}

#[test]
fn pty_master_closing_is_disconnected_not_a_hang() {
    let (master, path) = pty();
    let mut host = transport::open(&path).unwrap();
    assert_eq!(host.describe(), path);
    drop(master);
    let started = Instant::now();
    let mut buf = [0u8; 16];
    let result = host.read(&mut buf, Duration::from_secs(10));
    assert!(
        matches!(result, Err(TransportError::Disconnected)),
        "{result:?}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "hung on a dead pty"
    );
    assert!(matches!(
        host.write_all(b"x"),
        Err(TransportError::Disconnected) | Err(TransportError::Io(_))
    ));
}

#[test]
fn a_missing_port_names_the_path() {
    let err = transport::open("/dev/ttyACM-psg-does-not-exist")
        .err()
        .unwrap();
    assert!(matches!(err, TransportError::NotFound { .. }), "{err}");
    assert!(err.to_string().contains("/dev/ttyACM-psg-does-not-exist"));
    assert!(matches!(
        transport::open("ftp://x").err().unwrap(),
        TransportError::BadUrl(_)
    ));
    assert!(matches!(
        transport::open("").err().unwrap(),
        TransportError::BadUrl(_)
    ));
}

#[test]
fn a_held_port_is_busy_with_the_modem_manager_hint() {
    let (_master, path) = pty();
    let _first = transport::open(&path).unwrap();
    let err = transport::open(&path).err().expect("exclusive open");
    assert!(matches!(err, TransportError::Busy { .. }), "{err}");
    assert!(err.to_string().contains("ModemManager"));
}

#[test]
fn tcp_socket_url_round_trip_and_peer_close() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let server = std::thread::spawn(move || {
        let (stream, _) = listener.accept().unwrap();
        stream
    });
    let mut host = transport::open(&format!("socket://127.0.0.1:{port}")).unwrap();
    let stream = server.join().unwrap();
    let mut device = FdTransport::socket(OwnedFd::from(stream), "tcp-device");
    host.write_all(b"hello").unwrap();
    let mut buf = [0u8; 8];
    assert_eq!(device.read(&mut buf, Duration::from_secs(2)).unwrap(), 5);
    assert_eq!(
        host.read(&mut buf, Duration::from_millis(1)).unwrap(),
        0,
        "timeout is Ok(0)"
    );
    drop(device);
    assert!(matches!(
        host.read(&mut buf, Duration::from_secs(5)),
        Err(TransportError::Disconnected)
    ));
}

#[test]
fn tcp_refused_is_not_found() {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    // The listener is dropped: nobody listens there now.
    let err = transport::open(&format!("socket://127.0.0.1:{port}"))
        .err()
        .unwrap();
    assert!(matches!(err, TransportError::NotFound { .. }), "{err}");
    // the hint is about a listener, not about plugging in a device
    let msg = err.to_string();
    assert!(
        msg.contains("connection refused") && !msg.contains("plugged"),
        "{msg}"
    );
}
