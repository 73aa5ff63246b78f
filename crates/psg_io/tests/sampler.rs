//! The sampler on virtual time (exact, no sleeping) and on the real clock.
mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::TestDevice;
use psg_io::clock::{Clock, MonotonicClock, VirtualClock};
use psg_io::protocol::{FaultCode, Message};
use psg_io::psoc::{PsocConfig, PsocLink, Reopen};
use psg_io::sampler::{row_flags, Batch, Sampler, SamplerConfig, SamplerHandle, VentReason};
use psg_io::source::{Reading, Source, SourceError, SourceStats};
use psg_io::transport::{memory_pair, Transport, TransportError};

/// A source whose value is its poll count; optionally slow: every `slow_every`
/// polls it takes `slow_ns` of (virtual) time.
struct TestSource {
    name: String,
    channels: Vec<String>,
    polls: u64,
    latest: Option<Reading>,
    slow: Option<(Arc<VirtualClock>, u64, u64)>,
}

impl TestSource {
    fn new(name: &str) -> Self {
        TestSource {
            name: name.into(),
            channels: vec!["count".into(), "half".into()],
            polls: 0,
            latest: None,
            slow: None,
        }
    }
}

impl Source for TestSource {
    fn name(&self) -> &str {
        &self.name
    }
    fn channels(&self) -> &[String] {
        &self.channels
    }
    fn poll(&mut self, now_ns: u64) -> Result<(), SourceError> {
        self.polls += 1;
        self.latest = Some(Reading {
            host_ns: now_ns,
            device_us: Some(now_ns / 1000),
            values: vec![self.polls as f64, self.polls as f64 / 2.0],
            flags: 0,
        });
        if let Some((clock, every, ns)) = &self.slow {
            if self.polls % every == 0 {
                clock.sleep_until(clock.now_ns() + ns);
            }
        }
        Ok(())
    }
    fn latest(&self) -> Option<&Reading> {
        self.latest.as_ref()
    }
    fn stats(&self) -> SourceStats {
        SourceStats {
            packets: self.polls,
            ..SourceStats::default()
        }
    }
}

/// Read until the sampler has stopped by itself and the buffer is empty.
fn read_all(handle: &SamplerHandle) -> Batch {
    let mut all = Batch::default();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let b = handle.read(Some(Duration::from_millis(200)));
        if b.is_empty() && !handle.is_running() {
            let rest = handle.read(Some(Duration::ZERO));
            if rest.is_empty() {
                return all;
            }
            append(&mut all, rest);
            continue;
        }
        append(&mut all, b);
        assert!(Instant::now() < deadline, "sampler never finished");
    }
}

fn append(all: &mut Batch, b: Batch) {
    all.tick.extend(b.tick);
    all.host_time_s.extend(b.host_time_s);
    all.device_time_us.extend(b.device_time_us);
    all.values.extend(b.values);
    all.ages_ms.extend(b.ages_ms);
    all.flags.extend(b.flags);
}

fn config(rate_hz: f64, max_ticks: u64) -> SamplerConfig {
    SamplerConfig {
        rate_hz,
        max_ticks: Some(max_ticks),
        ..SamplerConfig::default()
    }
}

#[test]
fn virtual_time_gives_exact_ticks_without_overruns() {
    let clock = VirtualClock::new(5_000_000_000);
    let sources: Vec<Box<dyn Source>> = vec![
        Box::new(TestSource::new("a")),
        Box::new(TestSource::new("b")),
    ];
    let sampler = Sampler::with_parts(None, sources, clock.clone(), config(10.0, 1000)).unwrap();
    assert_eq!(
        sampler.columns(),
        &["a.count", "a.half", "b.count", "b.half"]
    );
    let handle = sampler.start().unwrap();
    let batch = read_all(&handle);
    handle.stop();
    assert_eq!(batch.len(), 1000);
    assert_eq!(batch.tick, (0..1000).collect::<Vec<u64>>());
    for (i, t) in batch.host_time_s.iter().enumerate() {
        assert!((t - (5.0 + i as f64 * 0.1)).abs() < 1e-9, "row {i} at {t}");
    }
    assert_eq!(batch.values.len(), 4000);
    assert_eq!(&batch.values[4 * 999..], &[1000.0, 500.0, 1000.0, 500.0]);
    assert!(batch.ages_ms.iter().all(|&a| a == 0.0));
    assert!(
        batch.flags.iter().all(|&f| f == 0),
        "clean rows carry no flags"
    );
    let stats = handle.stats();
    assert_eq!(
        (stats.ticks, stats.overruns, stats.dropped_rows),
        (1000, 0, 0)
    );
    assert_eq!((stats.p50_ms, stats.p99_ms, stats.max_ms), (0.0, 0.0, 0.0));
    assert_eq!(stats.sources.len(), 2);
    assert_eq!(stats.sources[0].1.packets, 1000);
    assert!(!stats.running);
    assert_eq!(clock.now_ns(), 5_000_000_000 + 999 * 100_000_000);
}

#[test]
fn a_full_buffer_drops_new_rows_and_counts_them() {
    let clock = VirtualClock::new(0);
    let cfg = SamplerConfig {
        buffer_rows: 10,
        ..config(100.0, 25)
    };
    let handle = Sampler::with_parts(None, vec![Box::new(TestSource::new("a"))], clock, cfg)
        .unwrap()
        .start()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while handle.is_running() {
        assert!(Instant::now() < deadline);
        std::thread::yield_now();
    }
    let stats = handle.stats();
    assert_eq!(stats.dropped_rows, 15);
    let batch = handle.read(Some(Duration::ZERO));
    assert_eq!(
        batch.tick,
        (0..10).collect::<Vec<u64>>(),
        "the buffered rows are kept"
    );
    handle.stop();
}

#[test]
fn missed_ticks_are_skipped_and_counted_never_bunched() {
    let clock = VirtualClock::new(0);
    let mut slow = TestSource::new("slow");
    // Every 7th poll takes 2.5 periods: the next tick is missed.
    slow.slow = Some((clock.clone(), 7, 250_000_000));
    let handle = Sampler::with_parts(None, vec![Box::new(slow)], clock, config(10.0, 70))
        .unwrap()
        .start()
        .unwrap();
    let batch = read_all(&handle);
    handle.stop();
    let stats = handle.stats();
    assert_eq!(batch.len(), 70);
    // Polls 7, 14, ..., 70 are slow; each but the last (it ends the run)
    // overruns the next two deadlines: 2.5 periods late.
    assert_eq!(stats.overruns, 18, "two ticks lost per slow poll");
    assert_eq!(*batch.tick.last().unwrap(), 70 + 18 - 1);
    for w in batch.tick.windows(2) {
        assert!(w[1] > w[0]);
    }
    for (i, (&t, &k)) in batch.host_time_s.iter().zip(&batch.tick).enumerate() {
        assert!(
            (t - k as f64 * 0.1).abs() < 1e-9,
            "row {i} (tick {k}) at {t}: off its deadline"
        );
    }
    for (i, w) in batch.host_time_s.windows(2).enumerate() {
        assert!(
            w[1] - w[0] >= 0.1 - 1e-9,
            "rows {i},{} bunched: {w:?}",
            i + 1
        );
    }
    let flagged = batch
        .flags
        .iter()
        .filter(|&&f| f & row_flags::AFTER_OVERRUN != 0)
        .count();
    assert_eq!(flagged, 9);
    assert!(
        stats.max_ms >= 150.0 - 1e-6,
        "lateness of the late ticks is recorded: {}",
        stats.max_ms
    );
}

#[test]
fn stale_and_missing_sources_are_flagged() {
    struct Silent(Vec<String>);
    impl Source for Silent {
        fn name(&self) -> &str {
            "silent"
        }
        fn channels(&self) -> &[String] {
            &self.0
        }
        fn poll(&mut self, _: u64) -> Result<(), SourceError> {
            Ok(())
        }
        fn latest(&self) -> Option<&Reading> {
            None
        }
        fn stats(&self) -> SourceStats {
            SourceStats::default()
        }
    }
    let clock = VirtualClock::new(0);
    let sources: Vec<Box<dyn Source>> = vec![
        Box::new(TestSource::new("ok")),
        Box::new(Silent(vec!["x".into()])),
    ];
    let handle = Sampler::with_parts(None, sources, clock, config(10.0, 3))
        .unwrap()
        .start()
        .unwrap();
    let batch = read_all(&handle);
    handle.stop();
    for (i, &f) in batch.flags.iter().enumerate() {
        assert!(f & row_flags::MISSING != 0 && f & row_flags::PARTIAL != 0);
        assert!(
            f & (1 << (row_flags::STALE_SOURCE_BASE + 1)) != 0,
            "source 1 is the stale one"
        );
        assert!(f & (1 << row_flags::STALE_SOURCE_BASE) == 0);
        assert!(batch.values[i * 3 + 2].is_nan());
        assert!(batch.ages_ms[i * 2 + 1].is_nan());
    }
}

/// The whole path in virtual time: sampler → PsocLink → memory pair → device
/// stepped by the clock hook.
fn device_sampler(cfg: SamplerConfig) -> (Sampler, Arc<Mutex<TestDevice>>) {
    let (host, device) = memory_pair();
    let device = Arc::new(Mutex::new(TestDevice::new(Box::new(device))));
    let clock = VirtualClock::new(1_000_000_000);
    let stepped = device.clone();
    clock.on_advance(Box::new(move |now| stepped.lock().unwrap().step_to(now)));
    let link =
        PsocLink::with_transport(Box::new(host), None, PsocConfig::default(), &*clock).unwrap();
    (
        Sampler::with_parts(Some(link), vec![], clock, cfg).unwrap(),
        device,
    )
}

#[test]
fn device_rows_heartbeat_controller_and_vent_on_stop() {
    let (sampler, device) = device_sampler(config(10.0, 50));
    assert_eq!(sampler.columns()[0], "psoc.pressure0_kpa");
    let sampler = sampler.with_controller(Box::new(|tick, _, _| match tick {
        10 => Some(vec![0.2, 0.4, 2.0]), // refused: 2.0 > 1
        20 => Some(vec![0.2, 0.4, 0.9]), // 0.9 is clamped to 0.58
        _ => None,
    }));
    let handle = sampler.start().unwrap();
    let batch = read_all(&handle);
    handle.stop();
    let stats = handle.stats();
    assert_eq!(batch.len(), 50);
    assert_eq!(stats.overruns, 0);
    let link = stats.link.clone().unwrap();
    assert_eq!(link.clamped, 1);
    assert!(
        stats.errors.iter().any(|e| e.contains("tick 10")),
        "{:?}",
        stats.errors
    );
    let received = device.lock().unwrap().received.clone();
    let heartbeats = received
        .iter()
        .filter(|m| matches!(m, Message::Heartbeat))
        .count();
    assert!(
        heartbeats >= 45,
        "one heartbeat per 10 Hz tick, got {heartbeats}"
    );
    assert_eq!(
        &received[received.len() - 2..],
        &[Message::Vent, Message::Stop]
    );
    let duties: Vec<_> = received
        .iter()
        .filter_map(|m| {
            if let Message::SetDuty(d) = m {
                Some(d.duty)
            } else {
                None
            }
        })
        .collect();
    assert_eq!(duties.len(), 1);
    assert_eq!(duties[0][2], (0.58f64 * 65535.0).floor() as u16);
    // Rows: device time present, pressure follows the duty (instant regulator).
    let k = handle.columns().len();
    assert!(batch.device_time_us.iter().all(|t| t.is_finite()));
    let row = 40;
    assert!(
        (batch.values[row * k] - 100.0).abs() < 2.0,
        "p0 {}",
        batch.values[row * k]
    );
    assert!((batch.values[row * k + 1] - 200.0).abs() < 2.0);
    assert!(batch.flags[5] & row_flags::VENTED != 0 && batch.flags[row] & row_flags::VENTED == 0);
    assert!(
        batch.ages_ms.iter().all(|&a| (0.0..=15.0).contains(&a)),
        "device stream at 100 Hz stays fresh"
    );
}

#[test]
fn commands_are_refused_synchronously() {
    let (sampler, device) = device_sampler(config(10.0, 5));
    let handle = sampler.start().unwrap();
    for bad in [
        vec![f64::NAN, 0.0, 0.0],
        vec![-1.0, 0.0, 0.0],
        vec![1.5, 0.0, 0.0],
        vec![0.1],
    ] {
        assert!(handle.set_duty(bad).is_err());
    }
    let _ = read_all(&handle);
    handle.stop();
    assert!(!device
        .lock()
        .unwrap()
        .received
        .iter()
        .any(|m| matches!(m, Message::SetDuty(_))));
}

#[test]
fn real_clock_ticks_on_absolute_deadlines() {
    let handle = Sampler::with_parts(
        None,
        vec![Box::new(TestSource::new("a"))],
        MonotonicClock::new(),
        config(200.0, 60),
    )
    .unwrap()
    .start()
    .unwrap();
    let batch = read_all(&handle);
    handle.stop();
    let stats = handle.stats();
    assert_eq!(
        batch.len() as u64 + stats.overruns,
        batch.tick.last().unwrap() + 1
    );
    let span = batch.host_time_s.last().unwrap() - batch.host_time_s[0];
    let ideal = (batch.tick.last().unwrap() - batch.tick[0]) as f64 * 0.005;
    assert!((span - ideal).abs() < 0.004, "drifted: {span} vs {ideal}");
    assert!(
        stats.p50_ms.is_finite() && stats.max_ms >= stats.p99_ms && stats.p99_ms >= stats.p50_ms
    );
}

#[test]
fn stop_is_prompt_even_at_one_hertz() {
    let cfg = SamplerConfig {
        rate_hz: 1.0,
        ..SamplerConfig::default()
    };
    let handle = Sampler::with_parts(
        None,
        vec![Box::new(TestSource::new("a"))],
        MonotonicClock::new(),
        cfg,
    )
    .unwrap()
    .start()
    .unwrap();
    let first = handle.read(Some(Duration::from_secs(5)));
    assert_eq!(first.tick, vec![0]);
    let started = Instant::now();
    handle.stop();
    assert!(
        started.elapsed() < Duration::from_millis(500),
        "stop took {:?}",
        started.elapsed()
    );
    assert!(!handle.is_running());
    assert!(
        handle.read(None).is_empty(),
        "read on a stopped sampler returns at once"
    );
}

#[test]
fn bad_settings_are_config_errors() {
    let clock = VirtualClock::new(0);
    for rate in [0.0, 0.5, 1001.0, f64::NAN] {
        let cfg = SamplerConfig {
            rate_hz: rate,
            ..SamplerConfig::default()
        };
        assert!(
            Sampler::with_parts(None, vec![], clock.clone(), cfg).is_err(),
            "rate {rate}"
        );
    }
    let twins: Vec<Box<dyn Source>> = vec![
        Box::new(TestSource::new("a")),
        Box::new(TestSource::new("a")),
    ];
    assert!(Sampler::with_parts(None, twins, clock, SamplerConfig::default()).is_err());
}

/// A source that, at chosen polls (one per tick), hands control to the test
/// thread and waits for it: the test then commands the sampler "at tick k"
/// exactly, with no sleep and no race against a virtual clock.
struct Gate {
    channels: Vec<String>,
    polls: u64,
    at: Vec<u64>,
    reached: std::sync::mpsc::Sender<u64>,
    resume: std::sync::mpsc::Receiver<()>,
    latest: Option<Reading>,
}

impl Source for Gate {
    fn name(&self) -> &str {
        "gate"
    }
    fn channels(&self) -> &[String] {
        &self.channels
    }
    fn poll(&mut self, now_ns: u64) -> Result<(), SourceError> {
        let tick = self.polls;
        self.polls += 1;
        self.latest = Some(Reading {
            host_ns: now_ns,
            device_us: None,
            values: vec![tick as f64],
            flags: 0,
        });
        if self.at.contains(&tick) {
            self.reached
                .send(tick)
                .expect("the test thread waits for the gate");
            // Bounded, so that a failing test cannot leave the sampler blocked here.
            let _ = self.resume.recv_timeout(Duration::from_secs(10));
        }
        Ok(())
    }
    fn latest(&self) -> Option<&Reading> {
        self.latest.as_ref()
    }
    fn stats(&self) -> SourceStats {
        SourceStats {
            packets: self.polls,
            ..SourceStats::default()
        }
    }
}

/// `(sampler, device, reached, resume)`: a device sampler with a [`Gate`] at `at`.
#[allow(clippy::type_complexity)]
fn gated_sampler(
    cfg: SamplerConfig,
    at: Vec<u64>,
) -> (
    Sampler,
    Arc<Mutex<TestDevice>>,
    std::sync::mpsc::Receiver<u64>,
    std::sync::mpsc::Sender<()>,
) {
    gated_sampler_with(cfg, at, None, PsocConfig::default())
}

/// [`gated_sampler`] with the link's `reopen` (a cable plugged back in) and settings.
#[allow(clippy::type_complexity)]
fn gated_sampler_with(
    cfg: SamplerConfig,
    at: Vec<u64>,
    reopen: Option<Reopen>,
    psoc: PsocConfig,
) -> (
    Sampler,
    Arc<Mutex<TestDevice>>,
    std::sync::mpsc::Receiver<u64>,
    std::sync::mpsc::Sender<()>,
) {
    let (host, device) = memory_pair();
    let device = Arc::new(Mutex::new(TestDevice::new(Box::new(device))));
    let clock = VirtualClock::new(1_000_000_000);
    let stepped = device.clone();
    clock.on_advance(Box::new(move |now| stepped.lock().unwrap().step_to(now)));
    let link = PsocLink::with_transport(Box::new(host), reopen, psoc, &*clock).unwrap();
    let (reached_tx, reached) = std::sync::mpsc::channel();
    let (resume, resume_rx) = std::sync::mpsc::channel();
    let gate = Gate {
        channels: vec!["tick".into()],
        polls: 0,
        at,
        reached: reached_tx,
        resume: resume_rx,
        latest: None,
    };
    (
        Sampler::with_parts(Some(link), vec![Box::new(gate)], clock, cfg).unwrap(),
        device,
        reached,
        resume,
    )
}

/// The duty vectors of every SET_DUTY, with the index of each in `received`.
fn set_duties(received: &[Message]) -> Vec<(usize, [u16; 3])> {
    received
        .iter()
        .enumerate()
        .filter_map(|(i, m)| {
            if let Message::SetDuty(d) = m {
                Some((i, [d.duty[0], d.duty[1], d.duty[2]]))
            } else {
                None
            }
        })
        .collect()
}

/// Applied duties (the device's own report) of row `row`.
fn applied(batch: &Batch, columns: &[String], row: usize) -> [f64; 3] {
    let k = columns.len();
    let at = |c: usize| {
        columns
            .iter()
            .position(|n| n == &format!("psoc.duty{c}"))
            .unwrap()
    };
    [0, 1, 2].map(|c| batch.values[row * k + at(c)])
}

#[test]
fn a_vent_beats_the_duty_schedule_and_stays_latched_until_set_duty() {
    const VENT_AT: u64 = 10;
    const USER_AT: u64 = 30;
    let (sampler, device, reached, resume) =
        gated_sampler(config(10.0, 40), vec![VENT_AT, USER_AT]);
    // A schedule that commands 0.3 at every tick (as psg-collect's virtual time does).
    let sampler = sampler.with_controller(Box::new(|_, _, _| Some(vec![0.3, 0.3, 0.3])));
    let handle = sampler.start().unwrap();
    assert_eq!(reached.recv().unwrap(), VENT_AT);
    handle.vent().unwrap();
    resume.send(()).unwrap();
    assert_eq!(reached.recv().unwrap(), USER_AT);
    let mid = handle.stats();
    handle.set_duty(vec![0.1, 0.1, 0.1]).unwrap();
    resume.send(()).unwrap();
    let batch = read_all(&handle);
    handle.stop();
    let end = handle.stats();

    let received = device.lock().unwrap().received.clone();
    // start() vents before the stream starts; the requested vent is the first after a SET_DUTY.
    let first_set = received
        .iter()
        .position(|m| matches!(m, Message::SetDuty(_)))
        .unwrap();
    let first_vent = first_set
        + received[first_set..]
            .iter()
            .position(|m| matches!(m, Message::Vent))
            .unwrap();
    assert!(
        first_vent < received.len() - 2,
        "the requested VENT went out before shutdown's VENT, STOP"
    );
    let sets = set_duties(&received);
    let scheduled = (0.3f64 * 65535.0).round() as u16;
    let user = (0.1f64 * 65535.0).round() as u16;
    assert!(sets
        .iter()
        .filter(|(i, _)| *i < first_vent)
        .all(|(_, d)| *d == [scheduled; 3]));
    assert_eq!(
        sets.iter().filter(|(i, _)| *i < first_vent).count() as u64,
        VENT_AT,
        "one schedule command per tick before the vent"
    );
    let after: Vec<_> = sets
        .iter()
        .filter(|(i, _)| *i > first_vent)
        .map(|(_, d)| *d)
        .collect();
    assert_eq!(
        after,
        vec![[user; 3]],
        "after the vent only the user's own command, never the schedule's"
    );

    // The device's applied duty: 0 from the tick after the vent until the user's command.
    let columns = handle.columns().to_vec();
    assert_eq!(
        applied(&batch, &columns, VENT_AT as usize),
        [0.3, 0.3, 0.3].map(|d: f64| f64::from((d * 65535.0).round() as u16) / 65535.0)
    );
    for row in (VENT_AT as usize + 1)..=(USER_AT as usize) {
        assert_eq!(
            applied(&batch, &columns, row),
            [0.0; 3],
            "row {row} is not vented"
        );
        assert!(
            batch.flags[row] & row_flags::VENTED != 0,
            "row {row} lacks the device's VENTED flag"
        );
    }
    for row in (USER_AT as usize + 1)..batch.len() {
        assert!(
            (applied(&batch, &columns, row)[0] - 0.1).abs() < 1e-4,
            "row {row}: the user's duty holds"
        );
    }
    assert_eq!(
        mid.vent_latch,
        Some(VentReason::Requested),
        "the vent is latched"
    );
    assert!(!mid.controller_active, "the vent turned the schedule off");
    assert_eq!(end.vent_latch, None, "set_duty lifts the latch");
    assert!(
        !end.controller_active,
        "the schedule stays off after the latch is lifted"
    );
}

#[test]
fn a_device_watchdog_fault_latches_the_vent_against_the_schedule() {
    const FAULT_AT_TICK: u64 = 8;
    let (host, device) = memory_pair();
    let device = Arc::new(Mutex::new(TestDevice::new(Box::new(device))));
    let clock = VirtualClock::new(1_000_000_000);
    let stepped = device.clone();
    // At 2.75 s the board reports its watchdog vented, as a real one does after
    // a 500 ms gap, and stays vented until SET_DUTY. Ticks fall at about
    // 2.0 s + k * 0.1 s (start() first waits for 1 s of still vented
    // pressure, from 1.0 s), so the fault arrives between ticks 7 and 8, with
    // margin either side.
    let fault_at_us = 2_000_000 + FAULT_AT_TICK * 100_000 - 50_000;
    let mut faulted = false;
    clock.on_advance(Box::new(move |now| {
        let mut dev = stepped.lock().unwrap();
        dev.step_to(now);
        if !faulted && now / 1000 >= fault_at_us {
            faulted = true;
            dev.duty = [0; 3];
            dev.send(
                now / 1000,
                Message::Fault {
                    code: FaultCode::WatchdogVented,
                    channel: 0xFF,
                    detail: 512,
                },
            );
        }
    }));
    let link =
        PsocLink::with_transport(Box::new(host), None, PsocConfig::default(), &*clock).unwrap();
    let sampler = Sampler::with_parts(Some(link), vec![], clock, config(10.0, 30))
        .unwrap()
        .with_controller(Box::new(|_, _, _| Some(vec![0.3, 0.3, 0.3])));
    let handle = sampler.start().unwrap();
    let batch = read_all(&handle);
    handle.stop();
    let stats = handle.stats();
    assert_eq!(stats.link.as_ref().unwrap().faults_watchdog, 1);
    let received = device.lock().unwrap().received.clone();
    let sets = set_duties(&received);
    // The fault lands with tick 8's poll: ticks 0..=7 commanded, nothing after.
    assert_eq!(sets.len() as u64, FAULT_AT_TICK, "{sets:?}");
    let columns = handle.columns().to_vec();
    for row in (FAULT_AT_TICK as usize + 1)..batch.len() {
        assert_eq!(
            applied(&batch, &columns, row),
            [0.0; 3],
            "row {row} re-pressurised after the watchdog vent"
        );
    }
    assert_eq!(stats.vent_latch, Some(VentReason::DeviceWatchdog));
    assert!(!stats.controller_active);
}

#[test]
fn an_external_feed_is_fused_fresh_then_stale_never_carried_forward() {
    use psg_io::external_source::ExternalFeed;
    let clock = VirtualClock::new(0);
    let feed = ExternalFeed::new("loadcell", &["fx_n"], clock.clone()).unwrap();
    let (reached_tx, reached) = std::sync::mpsc::channel();
    let (resume, resume_rx) = std::sync::mpsc::channel();
    let gate = Gate {
        channels: vec!["tick".into()],
        polls: 0,
        at: vec![3, 4, 8],
        reached: reached_tx,
        resume: resume_rx,
        latest: None,
    };
    let cfg = SamplerConfig {
        stale_after: Some(Duration::from_millis(150)),
        ..config(10.0, 12)
    };
    let sources: Vec<Box<dyn Source>> = vec![Box::new(gate), Box::new(feed.source())];
    let handle = Sampler::with_parts(None, sources, clock, cfg)
        .unwrap()
        .start()
        .unwrap();
    assert_eq!(handle.columns(), &["gate.tick", "loadcell.fx_n"]);
    // The reader pushes at ticks 3 and 4 (the gate is polled first), then goes silent.
    for (tick, value) in [(3, 10.0), (4, 20.0)] {
        assert_eq!(reached.recv().unwrap(), tick);
        feed.push(&[value], 0).unwrap();
        resume.send(()).unwrap();
    }
    assert_eq!(reached.recv().unwrap(), 8);
    feed.disconnected(); // the reader lost its bus
    resume.send(()).unwrap();
    let batch = read_all(&handle);
    handle.stop();
    let stale_bit = 1 << (row_flags::STALE_SOURCE_BASE + 1);
    for row in 0..12 {
        let (f, value, age) = (
            batch.flags[row],
            batch.values[2 * row + 1],
            batch.ages_ms[2 * row + 1],
        );
        match row {
            0..=2 => assert!(
                f & row_flags::MISSING != 0 && f & stale_bit != 0 && value.is_nan() && age.is_nan(),
                "row {row}"
            ),
            3 | 4 => assert!(
                f & stale_bit == 0 && age == 0.0 && value == [10.0, 20.0][row - 3],
                "row {row}: fresh, age {age}"
            ),
            5 => assert!(
                f & stale_bit == 0 && (age - 100.0).abs() < 1e-9,
                "row {row}: 100 ms old, still fresh"
            ),
            _ => {
                // Its age keeps growing from the push, and the row says it is stale.
                assert!(
                    f & row_flags::STALE != 0 && f & stale_bit != 0,
                    "row {row} not flagged stale"
                );
                assert!(
                    (age - 100.0 * (row - 4) as f64).abs() < 1e-9,
                    "row {row}: age {age}"
                );
                assert_eq!(f & row_flags::DISCONNECTED != 0, row >= 8, "row {row}");
            }
        }
    }
    let stats = handle.stats();
    assert_eq!(stats.sources[1].0, "loadcell");
    assert_eq!(
        (stats.sources[1].1.packets, stats.sources[1].1.disconnects),
        (2, 1)
    );
}

#[test]
fn a_set_duty_sent_before_stats_reported_a_device_vent_does_not_lift_it() {
    // The race psg-collect's loop had: it read stats() (no vent), the board
    // vented itself, and the duty it then sent arrived in the very tick that
    // latched the vent: it lifted the latch before any stats() reported it,
    // and re-pressurised a board that had vented itself.
    const PRESSURISE_AT: u64 = 2;
    const FAULT_BEFORE: u64 = 5; // the FAULT is on the wire when tick 6 polls
    const RACE_AT: u64 = 6; // the duty comes in during tick 6, after its poll
    const TOLD_AT: u64 = 10; // stats() reports the vent; a duty now is the user's word
    let (sampler, device, reached, resume) = gated_sampler(
        config(10.0, 14),
        vec![PRESSURISE_AT, FAULT_BEFORE, RACE_AT, TOLD_AT],
    );
    let handle = sampler.start().unwrap();
    assert_eq!(reached.recv().unwrap(), PRESSURISE_AT);
    handle.set_duty(vec![0.3, 0.3, 0.3]).unwrap();
    resume.send(()).unwrap();

    assert_eq!(reached.recv().unwrap(), FAULT_BEFORE);
    let before = handle.stats();
    assert_eq!(before.vent_latch, None);
    let sent_before_fault = {
        let mut dev = device.lock().unwrap();
        dev.duty = [0; 3];
        dev.send(
            0,
            Message::Fault {
                code: FaultCode::WatchdogVented,
                channel: 0xFF,
                detail: 512,
            },
        );
        dev.received.len()
    };
    resume.send(()).unwrap();

    assert_eq!(reached.recv().unwrap(), RACE_AT);
    handle.set_duty(vec![0.4, 0.4, 0.4]).unwrap();
    resume.send(()).unwrap();

    assert_eq!(reached.recv().unwrap(), TOLD_AT);
    let told = handle.stats();
    assert_eq!(
        told.vent_latch,
        Some(VentReason::DeviceWatchdog),
        "still latched"
    );
    assert_eq!(told.device_vents, 1);
    assert!(
        told.errors.iter().any(|e| e.contains("set_duty ignored")),
        "{:?}",
        told.errors
    );
    let raced = set_duties(&device.lock().unwrap().received[sent_before_fault..]);
    assert!(raced.is_empty(), "re-pressurised after the vent: {raced:?}");
    handle.set_duty(vec![0.2, 0.2, 0.2]).unwrap();
    resume.send(()).unwrap();
    let _ = read_all(&handle);
    handle.stop();

    let after = set_duties(&device.lock().unwrap().received[sent_before_fault..]);
    let user = (0.2f64 * 65535.0).round() as u16;
    assert_eq!(
        after.iter().map(|(_, d)| *d).collect::<Vec<_>>(),
        vec![[user; 3]],
        "only the duty sent once stats() had reported the vent"
    );
    assert_eq!(handle.stats().vent_latch, None, "that one lifts the latch");
}

#[test]
fn duties_refused_on_a_changed_board_still_leave_its_watchdog_fed() {
    // The cable is pulled at tick SWAP_AT and another board (serial 777) answers
    // the reconnect. From tick FROM on the host commands a duty at every tick,
    // as psg-collect's episode loop does; the link refuses each (board changed),
    // and nothing else would go out, so the heartbeat must: a real board vents
    // itself after 500 ms without a frame.
    const SWAP_AT: u64 = 10;
    const FROM: u64 = 20;
    const TICKS: u64 = 40;
    let (next_host, next_device) = memory_pair();
    let mut spare = Some(next_host);
    let reopen: Reopen = Box::new(move || match spare.take() {
        Some(t) => Ok(Box::new(t) as Box<dyn Transport>),
        None => Err(TransportError::NotFound {
            path: "memory".into(),
        }),
    });
    let psoc = PsocConfig {
        reconnect_interval: Duration::from_millis(10),
        ..PsocConfig::default()
    };
    let gates: Vec<u64> = std::iter::once(SWAP_AT).chain(FROM..TICKS).collect();
    let (sampler, device, reached, resume) =
        gated_sampler_with(config(10.0, TICKS), gates, Some(reopen), psoc);
    let handle = sampler.start().unwrap();

    assert_eq!(reached.recv().unwrap(), SWAP_AT);
    let mut next = TestDevice::new(Box::new(next_device));
    next.info.serial = 777;
    drop(std::mem::replace(&mut *device.lock().unwrap(), next));
    resume.send(()).unwrap();

    let mut received_before = 0;
    for tick in FROM..TICKS {
        assert_eq!(reached.recv().unwrap(), tick);
        if tick == FROM {
            let stats = handle.stats();
            let link = stats.link.as_ref().unwrap();
            assert_eq!(
                (link.reconnects, link.board_changes),
                (1, 1),
                "the new board is in place before the duties start"
            );
            received_before = device.lock().unwrap().received.len();
        }
        let _ = handle.stats(); // acknowledge the reconnect's vent, so the duty is not set aside for it
        handle.set_duty(vec![0.3, 0.3, 0.3]).unwrap();
        resume.send(()).unwrap();
    }
    let _ = read_all(&handle);
    handle.stop();
    let stats = handle.stats();

    let refused = stats
        .errors
        .iter()
        .filter(|e| e.contains("psoc:") && e.contains("777"))
        .count() as u64;
    assert_eq!(
        refused,
        TICKS - FROM,
        "every duty reached the link and was refused: {:?}",
        stats.errors
    );
    let received = device.lock().unwrap().received.clone();
    let during = &received[received_before..];
    assert!(
        set_duties(during).is_empty(),
        "no duty reaches another board"
    );
    let heartbeats = during
        .iter()
        .filter(|m| matches!(m, Message::Heartbeat))
        .count() as u64;
    assert!(
        heartbeats >= TICKS - FROM - 1,
        "one heartbeat a tick while the duties were refused, got {heartbeats}: {during:?}"
    );
}
