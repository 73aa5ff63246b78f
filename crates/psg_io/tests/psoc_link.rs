//! The device session against the test device, over the in-memory pair.
mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{spawn_device, TestDevice};
use psg_io::clock::{Clock, MonotonicClock, VirtualClock};
use psg_io::protocol::{FaultCode, Message};
use psg_io::psoc::{LinkEvent, PsocConfig, PsocError, PsocLink};
use psg_io::source::{flags, Source, SourceError};
use psg_io::transport::{memory_pair, Transport};

/// A link to a device stepped by a virtual clock: deterministic, no threads.
fn virtual_link(config: PsocConfig) -> (PsocLink, Arc<Mutex<TestDevice>>, Arc<VirtualClock>) {
    let (host, device) = memory_pair();
    let device = Arc::new(Mutex::new(TestDevice::new(Box::new(device))));
    let clock = VirtualClock::new(1_000_000_000);
    let stepped = device.clone();
    clock.on_advance(Box::new(move |now| stepped.lock().unwrap().step_to(now)));
    let link = PsocLink::with_transport(Box::new(host), None, config, &*clock).expect("handshake");
    (link, device, clock)
}

fn settle(clock: &VirtualClock, link: &mut PsocLink, ms: u64) {
    let end = clock.now_ns() + ms * 1_000_000;
    while clock.now_ns() < end {
        clock.sleep_until(clock.now_ns() + 1_000_000);
        let _ = link.poll(clock.now_ns());
    }
}

#[test]
fn handshake_reads_info_and_builds_the_safe_limit() {
    let (link, device, _clock) = virtual_link(PsocConfig::default());
    assert_eq!(link.info().serial, 4242);
    assert_eq!(link.n_channels(), 3);
    // 290 kPa of 500 kPa full scale at 10 V / 10 V gain: duty 0.58.
    for &m in link.max_duty() {
        assert!((m - 0.58).abs() < 1e-9, "max duty {m}");
    }
    assert_eq!(device.lock().unwrap().received, vec![Message::GetInfo]);
    assert_eq!(link.channels().len(), 3 * 6 + 1);
}

#[test]
fn a_silent_device_is_a_typed_timeout() {
    let (host, device) = memory_pair();
    let (stop, thread) = spawn_device(Box::new(device), |d| d.mute = true);
    let config = PsocConfig {
        handshake_timeout: Duration::from_millis(150),
        ..PsocConfig::default()
    };
    let Err(err) = PsocLink::with_transport(Box::new(host), None, config, &MonotonicClock) else {
        panic!("must time out")
    };
    assert!(
        matches!(
            err,
            PsocError::Timeout {
                what: "GET_INFO",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("GET_INFO"));
    // The failed handshake dropped the host end, so the device thread may have ended already.
    let _ = stop.send(());
    thread.join().unwrap();
}

#[test]
fn invalid_duties_are_refused_and_nothing_is_sent() {
    let (mut link, device, clock) = virtual_link(PsocConfig::default());
    for bad in [
        vec![f64::NAN, 0.0, 0.0],
        vec![-0.01, 0.0, 0.0],
        vec![0.0, 1.0001, 0.0],
        vec![0.1, 0.1],
    ] {
        let err = link
            .set_duty(&bad, clock.now_ns())
            .expect_err("must refuse");
        assert!(matches!(err, PsocError::Safety(_)), "{bad:?}: {err}");
    }
    settle(&clock, &mut link, 5);
    assert_eq!(
        device.lock().unwrap().received,
        vec![Message::GetInfo],
        "a refused duty reached the device"
    );
    assert_eq!(link.counters().frames_sent, 0);
}

#[test]
fn duties_are_clamped_to_the_pressure_limit() {
    let (mut link, device, clock) = virtual_link(PsocConfig::default());
    link.set_duty(&[1.0, 0.5, 0.0], clock.now_ns()).unwrap();
    settle(&clock, &mut link, 5);
    let sent = device.lock().unwrap().duty;
    assert_eq!(
        sent,
        [
            (0.58f64 * 65535.0).floor() as u16,
            (0.5f64 * 65535.0).round() as u16,
            0
        ]
    );
    assert_eq!(link.counters().clamped, 1);
    assert_eq!(link.counters().acks, 1);
    // A lower configured limit lowers the clamp.
    let (mut low, device, clock) = virtual_link(PsocConfig {
        max_pressure_kpa: Some(100.0),
        ..PsocConfig::default()
    });
    low.set_duty(&[1.0, 1.0, 1.0], clock.now_ns()).unwrap();
    settle(&clock, &mut low, 5);
    assert!(device
        .lock()
        .unwrap()
        .duty
        .iter()
        .all(|&d| f64::from(d) / 65535.0 <= 0.2));
}

#[test]
fn streaming_converts_to_gauge_pressure_against_the_captured_atmosphere() {
    let (mut link, device, clock) = virtual_link(PsocConfig::default());
    link.start_stream(100, &*clock).unwrap();
    assert!(device.lock().unwrap().received.starts_with(&[
        Message::GetInfo,
        Message::Vent,
        Message::Start { rate_hz: 100 }
    ]));
    let vented = link.latest().expect("samples after start").clone();
    assert!(
        vented.values[0].abs() < 1.0,
        "vented gauge pressure {}",
        vented.values[0]
    );
    assert!(vented.flags & flags::VENTED != 0);
    link.set_duty(&[0.4, 0.2, 0.0], clock.now_ns()).unwrap();
    settle(&clock, &mut link, 50);
    let r = link.latest().unwrap();
    // 0.4 duty → 4 V·2 = 8 V → 200 kPa; 0.2 → 100 kPa (ADC quantisation ~0.4 kPa).
    assert!((r.values[0] - 200.0).abs() < 2.0, "p0 {}", r.values[0]);
    assert!((r.values[1] - 100.0).abs() < 2.0, "p1 {}", r.values[1]);
    assert!(r.values[2].abs() < 2.0);
    assert!(r.flags & flags::VENTED == 0);
    // Applied and commanded duties are columns.
    let duty0 = link.channels().iter().position(|c| c == "duty0").unwrap();
    let cmd0 = link
        .channels()
        .iter()
        .position(|c| c == "cmd_duty0")
        .unwrap();
    assert!((r.values[duty0] - 0.4).abs() < 1e-4 && (r.values[cmd0] - 0.4).abs() < 1e-4);
    let device_us = r.device_us.unwrap();
    assert!(device_us > 0);
    assert!(r.host_ns <= clock.now_ns());
    assert_eq!(link.stats().gaps, 0);
    assert!(link.stats().packets > 5);
}

#[test]
fn fault_frames_become_events_counters_and_flags() {
    let (mut link, device, clock) = virtual_link(PsocConfig::default());
    link.start_stream(100, &*clock).unwrap();
    device.lock().unwrap().send(
        0,
        Message::Fault {
            code: FaultCode::WatchdogVented,
            channel: 0xFF,
            detail: 512,
        },
    );
    settle(&clock, &mut link, 30);
    assert_eq!(link.counters().faults_watchdog, 1);
    let events = link.drain_events();
    assert!(
        events.iter().any(|e| matches!(
            e,
            LinkEvent::Fault {
                code: FaultCode::WatchdogVented,
                detail: 512,
                ..
            }
        )),
        "{events:?}"
    );
    // A wrong-length SET_DUTY cannot be built through the API; NACKs still
    // surface when the device refuses something.
    device.lock().unwrap().send(
        0,
        Message::Nack {
            seq: 1,
            msg_type: 4,
            code: psg_io::protocol::NackCode::Busy,
        },
    );
    settle(&clock, &mut link, 2);
    assert_eq!(link.counters().nacks, 1);
}

#[test]
fn unplug_is_a_state_and_the_link_reconnects() {
    let (host, device) = memory_pair();
    // The reopen closure hands out the next pair's host end.
    let (next_host, next_device) = memory_pair();
    let mut spare = Some(next_host);
    let reopen: psg_io::psoc::Reopen = Box::new(move || match spare.take() {
        Some(t) => Ok(Box::new(t) as Box<dyn Transport>),
        None => Err(psg_io::transport::TransportError::NotFound {
            path: "memory".into(),
        }),
    });
    let device = Arc::new(Mutex::new(TestDevice::new(Box::new(device))));
    let clock = VirtualClock::new(0);
    let stepped = device.clone();
    clock.on_advance(Box::new(move |now| stepped.lock().unwrap().step_to(now)));
    let config = PsocConfig {
        reconnect_interval: Duration::from_millis(10),
        ..PsocConfig::default()
    };
    let mut link = PsocLink::with_transport(Box::new(host), Some(reopen), config, &*clock).unwrap();
    link.start_stream(100, &*clock).unwrap();
    link.set_duty(&[0.3, 0.3, 0.3], clock.now_ns()).unwrap();
    settle(&clock, &mut link, 20);

    // Pull the cable: the device's end goes away.
    let replacement = TestDevice::new(Box::new(next_device));
    let old = std::mem::replace(&mut *device.lock().unwrap(), replacement);
    drop(old);
    clock.sleep_until(clock.now_ns() + 1_000_000);
    let Err(err) = link.poll(clock.now_ns()) else {
        panic!("disconnect must surface")
    };
    assert!(matches!(err, SourceError::Disconnected { .. }), "{err}");
    assert!(!link.is_connected());
    assert_eq!(link.stats().disconnects, 1);
    assert!(link.set_duty(&[0.1, 0.1, 0.1], clock.now_ns()).is_err());

    // Polling on retries; the new device is handshaken and streams again, vented.
    settle(&clock, &mut link, 100);
    assert!(link.is_connected());
    assert_eq!(link.counters().reconnects, 1);
    assert_eq!(link.commanded(), &[0.0, 0.0, 0.0]);
    let received = device.lock().unwrap().received.clone();
    assert!(
        received.starts_with(&[
            Message::GetInfo,
            Message::Vent,
            Message::Start { rate_hz: 100 }
        ]),
        "{received:?}"
    );
    assert!(
        link.latest().unwrap().host_ns + 20_000_000 > clock.now_ns(),
        "samples must resume"
    );
    let events = link.drain_events();
    assert!(events
        .iter()
        .any(|e| matches!(e, LinkEvent::Disconnected { .. })));
    assert!(events
        .iter()
        .any(|e| matches!(e, LinkEvent::Reconnected { .. })));
}

#[test]
fn real_time_link_streams_from_a_device_thread() {
    let (host, device) = memory_pair();
    let (stop, thread) = spawn_device(Box::new(device), |_| {});
    let clock = MonotonicClock;
    let mut link =
        PsocLink::with_transport(Box::new(host), None, PsocConfig::default(), &clock).unwrap();
    link.start_stream(200, &clock).unwrap();
    link.set_duty(&[0.2, 0.0, 0.0], clock.now_ns()).unwrap();
    // Wait (bounded) until the applied duty shows up in the stream.
    let deadline = clock.now_ns() + 2_000_000_000;
    loop {
        let _ = link.poll(clock.now_ns());
        if link.latest().is_some_and(|r| r.values[0] > 90.0) {
            break;
        }
        assert!(clock.now_ns() < deadline, "duty never applied");
        clock.sleep_until(clock.now_ns() + 1_000_000);
    }
    link.shutdown(clock.now_ns());
    stop.send(()).unwrap();
    let device = thread.join().unwrap();
    let tail: Vec<_> = device.received.iter().rev().take(2).cloned().collect();
    assert_eq!(
        tail,
        vec![Message::Stop, Message::Vent],
        "shutdown must VENT then STOP"
    );
}

/// The atmospheric reference events in `events`, in order.
fn references(events: &[LinkEvent]) -> Vec<psg_io::psoc::AtmosphericReference> {
    events
        .iter()
        .filter_map(|e| match e {
            LinkEvent::ReferenceTaken { reference, .. } => Some(reference.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn the_reference_waits_until_the_vented_pressure_is_still() {
    // A run that starts right after a pressurised one: the chamber still holds
    // 12 kPa gauge (110 kPa absolute) and vents with a 0.2 s time constant.
    // Taken at once, the reference would read about 108 kPa as the atmosphere.
    let (mut link, device, clock) = virtual_link(PsocConfig::default());
    let start_us = clock.now_ns() / 1000;
    device.lock().unwrap().residual = Some((12.0, 0.2, start_us));
    link.start_stream(100, &*clock).unwrap();
    let atm = link.model().atmospheric_kpa();
    for (c, &a) in atm.iter().enumerate().take(3) {
        assert!(
            (a - 98.0).abs() < 0.35,
            "channel {c}: reference {a} kPa, the room has 98"
        );
    }
    let r = link.reference().expect("a captured reference").clone();
    assert_eq!(r.index, 1);
    assert_eq!(r.atmospheric_kpa, atm[..3].to_vec());
    assert!(
        r.settle_s >= 1.0,
        "still for the window first: {}",
        r.settle_s
    );
    assert!(r.samples >= 40, "{} samples", r.samples);
    assert_eq!(link.counters().references_taken, 1);
    assert_eq!(references(&link.drain_events()), vec![r]);
    let vented = link.latest().unwrap();
    assert!(
        vented.values[0].abs() < 0.5,
        "vented gauge {}",
        vented.values[0]
    );
}

#[test]
fn a_pressure_that_never_reads_as_the_atmosphere_is_a_typed_timeout() {
    // A stuck sensor: perfectly still, but at 250 kPa absolute, no atmosphere.
    let config = PsocConfig {
        atmosphere_timeout: Duration::from_secs(3),
        ..PsocConfig::default()
    };
    let (mut link, device, clock) = virtual_link(config);
    device.lock().unwrap().stuck_abs_kpa = Some(250.0);
    let began = clock.now_ns();
    let Err(err) = link.start_stream(100, &*clock) else {
        panic!("a stuck sensor must not become the reference")
    };
    let PsocError::NotSettled(detail) = &err else {
        panic!("expected NotSettled, got {err}")
    };
    let (after, last_mean_kpa) = (detail.after, &detail.last_mean_kpa);
    assert_eq!(after, Duration::from_secs(3));
    assert!(
        last_mean_kpa.iter().all(|&p| (p - 250.0).abs() < 1.0),
        "{last_mean_kpa:?}"
    );
    assert!(err.to_string().contains("not still"), "{err}");
    let waited = clock.now_ns() - began;
    assert!(
        (3_000_000_000..3_100_000_000).contains(&waited),
        "gave up after {waited} ns"
    );
    assert!(link.reference().is_none());
    assert_eq!(link.counters().reference_timeouts, 1);
}

/// A link whose device is swapped for `replacement` (its cable pulled and
/// plugged back in); returns the link after the reconnect.
fn reconnect_to(replacement: impl FnOnce(&mut TestDevice)) -> (PsocLink, Arc<VirtualClock>) {
    let (host, device) = memory_pair();
    let (next_host, next_device) = memory_pair();
    let mut spare = Some(next_host);
    let reopen: psg_io::psoc::Reopen = Box::new(move || match spare.take() {
        Some(t) => Ok(Box::new(t) as Box<dyn Transport>),
        None => Err(psg_io::transport::TransportError::NotFound {
            path: "memory".into(),
        }),
    });
    let device = Arc::new(Mutex::new(TestDevice::new(Box::new(device))));
    let clock = VirtualClock::new(1_000_000_000);
    let stepped = device.clone();
    clock.on_advance(Box::new(move |now| stepped.lock().unwrap().step_to(now)));
    let config = PsocConfig {
        reconnect_interval: Duration::from_millis(10),
        ..PsocConfig::default()
    };
    let mut link = PsocLink::with_transport(Box::new(host), Some(reopen), config, &*clock).unwrap();
    link.start_stream(100, &*clock).unwrap();
    link.set_duty(&[0.3, 0.3, 0.3], clock.now_ns()).unwrap();
    settle(&clock, &mut link, 20);
    let mut next = TestDevice::new(Box::new(next_device));
    replacement(&mut next);
    drop(std::mem::replace(&mut *device.lock().unwrap(), next));
    settle(&clock, &mut link, 2);
    assert_eq!(link.counters().disconnects, 1);
    (link, clock)
}

#[test]
fn the_reference_is_retaken_after_a_reconnect() {
    // The board comes back in another room (96 kPa) with its chambers still
    // venting 40 kPa: the old reference is wrong, one taken at once too.
    let now_us = 2_100_000;
    let (mut link, clock) = reconnect_to(|d| {
        d.atmosphere_kpa = 96.0;
        d.residual = Some((40.0, 0.2, now_us));
    });
    settle(&clock, &mut link, 100);
    assert_eq!(link.counters().reconnects, 1);
    assert_eq!(
        link.counters().references_taken,
        1,
        "not before the pressure is still"
    );
    settle(&clock, &mut link, 2000);
    assert_eq!(link.counters().references_taken, 2);
    let r = link.reference().unwrap().clone();
    assert_eq!(r.index, 2);
    assert!(
        r.atmospheric_kpa.iter().all(|&a| (a - 96.0).abs() < 0.35),
        "{r:?}"
    );
    assert!(r.settle_s >= 1.0);
    let events = link.drain_events();
    let taken = references(&events);
    assert_eq!(taken.len(), 2, "{events:?}");
    assert!((taken[0].atmospheric_kpa[0] - 98.0).abs() < 0.35);
    assert_eq!(taken[1], r);
    assert!(
        link.latest().unwrap().values[0].abs() < 0.5,
        "gauge against the new room"
    );
    assert_eq!(link.counters().board_changes, 0);
    link.set_duty(&[0.1, 0.1, 0.1], clock.now_ns()).unwrap();
}

#[test]
fn a_board_that_changed_across_a_reconnect_is_refused_duties() {
    // Another board (serial) with another supply divider: the calibration and
    // the duty limits of the session no longer apply.
    let (mut link, clock) = reconnect_to(|d| {
        d.info.serial = 777;
        d.info.supply_divider_milli = 3000;
    });
    settle(&clock, &mut link, 100);
    assert_eq!(link.counters().reconnects, 1);
    assert_eq!(link.counters().board_changes, 1);
    let detail = link
        .board_changed()
        .expect("the change is kept")
        .to_string();
    assert!(detail.contains("serial 4242 -> 777"), "{detail}");
    assert!(
        detail.contains("supply_divider_milli 2000 -> 3000"),
        "{detail}"
    );
    let events = link.drain_events();
    assert!(
        events
            .iter()
            .any(|e| matches!(e, LinkEvent::BoardChanged { detail: d, .. } if *d == detail)),
        "{events:?}"
    );
    let Err(err) = link.set_duty(&[0.1, 0.1, 0.1], clock.now_ns()) else {
        panic!("duties must be refused on another board")
    };
    assert!(matches!(err, PsocError::BoardChanged { .. }), "{err}");
    assert_eq!(link.commanded(), &[0.0, 0.0, 0.0]);
}

#[test]
fn the_wait_for_still_pressure_feeds_the_board_watchdog() {
    // The wait (1 s) outlasts the board's 500 ms watchdog: heartbeats go out
    // at least every 200 ms, so the board never vents by itself meanwhile.
    let (mut link, device, clock) = virtual_link(PsocConfig::default());
    link.start_stream(100, &*clock).unwrap();
    let received = device.lock().unwrap().received.clone();
    let beats = received
        .iter()
        .filter(|m| matches!(m, Message::Heartbeat))
        .count();
    assert!(
        beats >= 5,
        "{beats} heartbeats in the 1 s wait: {received:?}"
    );
}
