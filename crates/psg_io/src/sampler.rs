//! The fixed-rate sampler: one Rust thread that wakes on absolute deadlines,
//! polls every source, fuses their latest values into one row and sends the
//! device its heartbeat and the latest commanded duties. It never touches
//! Python; rows wait in a bounded buffer for [`SamplerHandle::read`].
//!
//! ```text
//! let sampler = Sampler::with_parts(Some(link), vec![loadcell, mocap], clock, SamplerConfig::default())?;
//! let handle = sampler.start()?;     // VENT, START, atmosphere, then the thread
//! handle.set_duty(vec![0.3, 0.3, 0.3])?;
//! let batch = handle.read(Some(Duration::from_millis(500)));
//! let stats = handle.stats();
//! handle.stop();                      // joins; the device is vented and stopped
//! ```
//!
//! Tick `k` is due at `start + k * period` (computed from `k`, so rounding
//! never accumulates into drift). A tick the thread wakes for more than one
//! period late (a stall, a slow source) is skipped, with every other passed
//! tick, and counted as an overrun; the thread then sleeps to the next future
//! deadline. Rows carry the tick index, so a consumer sees the hole, every
//! row lies within one period of its deadline, and rows are never bunched.
//!
//! Venting is latched: `vent()`, a device FAULT that vented the board
//! (watchdog, overpressure) or a reconnect holds every channel at 0 and turns
//! a [`Controller`] off for good; only an explicit `set_duty` commands duties
//! again. A schedule can therefore never re-pressurise a vented gripper.
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::clock::{reduce_timer_slack, request_realtime, Clock};
use crate::psoc::{validate_duties, LinkCounters, LinkEvent, PsocError, PsocLink};
use crate::source::{flags, Source, SourceError, SourceStats};

/// Bits of a row's `flags`.
pub mod row_flags {
    /// Some source's value is older than `stale_after`.
    pub const STALE: u32 = 1 << 0;
    /// Some source has no value yet (its columns are NaN).
    pub const MISSING: u32 = 1 << 1;
    /// A sensor reads at or beyond its range.
    pub const SATURATED: u32 = 1 << 2;
    /// The device has its valves vented.
    pub const VENTED: u32 = 1 << 3;
    /// A device fault was reported with or before this row.
    pub const FAULT: u32 = 1 << 4;
    /// The device watchdog tripped.
    pub const WATCHDOG: u32 = 1 << 5;
    /// Some value in the row is NaN (occluded marker, missing channel).
    pub const PARTIAL: u32 = 1 << 6;
    /// A source is disconnected.
    pub const DISCONNECTED: u32 = 1 << 7;
    /// One or more ticks right before this row were skipped (overrun).
    pub const AFTER_OVERRUN: u32 = 1 << 8;
    /// Bit `STALE_SOURCE_BASE + i`: source `i` (in `sources` order) is stale
    /// or missing. Sources beyond 16 share bit 31.
    pub const STALE_SOURCE_BASE: u32 = 16;
}

/// Sampler settings.
#[derive(Clone, Debug)]
pub struct SamplerConfig {
    /// Tick rate, Hz (1-1000).
    pub rate_hz: f64,
    /// Rows kept for `read`; beyond this new rows are dropped and counted.
    pub buffer_rows: usize,
    /// Send HEARTBEAT when no other frame went out for `heartbeat_interval`.
    pub heartbeat: bool,
    /// Longest gap between two frames to the device (watchdog is 500 ms).
    pub heartbeat_interval: Duration,
    /// SAMPLE rate asked of the device; `None` = max(tick rate, 100 Hz),
    /// capped at the board's maximum, so the fused value is fresh.
    pub device_rate_hz: Option<u16>,
    /// A value older than this is flagged stale; `None` = max(2 ticks, 50 ms).
    pub stale_after: Option<Duration>,
    /// Lower the sampler thread's timer slack to 1 ns.
    pub reduce_timer_slack: bool,
    /// Stop by itself after this many ticks (virtual-time data generation).
    pub max_ticks: Option<u64>,
    /// Opt-in SCHED_FIFO priority (1-99) for the sampler thread on a real
    /// clock; refused quietly without the privilege (see `stats().realtime`).
    pub realtime_priority: Option<i32>,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        SamplerConfig {
            rate_hz: 10.0,
            buffer_rows: 100_000,
            heartbeat: true,
            heartbeat_interval: Duration::from_millis(100),
            device_rate_hz: None,
            stale_after: None,
            reduce_timer_slack: true,
            max_ticks: None,
            realtime_priority: None,
        }
    }
}

/// Why the sampler could not be built, started or commanded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SamplerError {
    #[error("invalid sampler setting: {0}")]
    Config(String),
    #[error(transparent)]
    Device(#[from] PsocError),
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error("the sampler is not running")]
    NotRunning,
    #[error("no device is attached to this sampler")]
    NoDevice,
}

/// Rows in column-major buffers, moved out whole by `read` (no copy).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Tick index of each row (gaps = skipped ticks or dropped rows).
    pub tick: Vec<u64>,
    /// Host clock at the tick's wake-up, seconds.
    pub host_time_s: Vec<f64>,
    /// Device timestamp of the PSoC's latest sample, µs; NaN if none.
    pub device_time_us: Vec<f64>,
    /// Row-major `rows x columns` values.
    pub values: Vec<f64>,
    /// Row-major `rows x sources` ages of each source's value, ms; NaN if none.
    pub ages_ms: Vec<f64>,
    /// [`row_flags`] of each row.
    pub flags: Vec<u32>,
}

impl Batch {
    pub fn len(&self) -> usize {
        self.tick.len()
    }
    pub fn is_empty(&self) -> bool {
        self.tick.is_empty()
    }
}

/// Statistics readable at any time.
#[derive(Clone, Debug, Default)]
pub struct SamplerStats {
    /// Ticks executed (rows produced, buffered or dropped).
    pub ticks: u64,
    /// Ticks skipped because their deadline had passed.
    pub overruns: u64,
    /// Rows dropped because the buffer was full.
    pub dropped_rows: u64,
    /// Lateness (wake − deadline) percentiles and maximum, ms.
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// Lateness of the latest tick, ms (the drift of the time line).
    pub last_lateness_ms: f64,
    /// Index of the latest tick.
    pub last_tick: u64,
    /// Whether `prctl(PR_SET_TIMERSLACK, 1)` was accepted.
    pub timer_slack_reduced: bool,
    /// Whether the thread runs under SCHED_FIFO.
    pub realtime: bool,
    /// `(name, stats)` of every source, device first.
    pub sources: Vec<(String, SourceStats)>,
    /// Device session counters (faults, NACKs, clamps), if a device is attached.
    pub link: Option<LinkCounters>,
    /// Last device events (faults, NACKs, disconnects), oldest first.
    pub events: Vec<LinkEvent>,
    /// Errors from sources or commands, oldest first (bounded).
    pub errors: Vec<String>,
    /// The thread is running.
    pub running: bool,
    /// Why the device is held vented, if it is: set by `vent()`, by a device
    /// FAULT that vented it (watchdog, overpressure) or by a reconnect; lifted
    /// only by an explicit `set_duty`.
    pub vent_latch: Option<VentReason>,
    /// A controller is attached and still commanding (a vent turns it off).
    pub controller_active: bool,
}

/// Why the sampler holds the device vented.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VentReason {
    /// `SamplerHandle::vent()`.
    Requested,
    /// The device reported FAULT(WATCHDOG_VENTED) or flagged its watchdog.
    DeviceWatchdog,
    /// The device reported FAULT(OVERPRESSURE) and vented.
    DeviceOverpressure,
    /// The link came back; a device that reappears is vented.
    Reconnected,
}

/// Lateness histogram: 1 µs bins up to 50 ms, above that only the maximum.
struct Jitter {
    bins: Vec<u64>,
    over: u64,
    count: u64,
    max_ns: u64,
}

const JITTER_BIN_NS: u64 = 1_000;
const JITTER_BINS: usize = 50_000;

impl Jitter {
    fn new() -> Self {
        Jitter {
            bins: vec![0; JITTER_BINS],
            over: 0,
            count: 0,
            max_ns: 0,
        }
    }
    fn record(&mut self, lateness_ns: u64) {
        let bin = (lateness_ns / JITTER_BIN_NS) as usize;
        match self.bins.get_mut(bin) {
            Some(b) => *b += 1,
            None => self.over += 1,
        }
        self.count += 1;
        self.max_ns = self.max_ns.max(lateness_ns);
    }
    /// The `q`-quantile, ms (upper edge of its bin).
    fn quantile_ms(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &b) in self.bins.iter().enumerate() {
            seen += b;
            if seen >= rank {
                return ((i as u64 + 1) * JITTER_BIN_NS).min(self.max_ns) as f64 / 1e6;
            }
        }
        self.max_ns as f64 / 1e6
    }
}

/// Shared between the thread and the handle.
struct Shared {
    buffer: Mutex<Buffered>,
    ready: Condvar,
    /// The counters and the lateness histogram.
    stats: Mutex<(SamplerStats, Jitter)>,
}

struct Buffered {
    batch: Batch,
    running: bool,
}

enum Command {
    SetDuty(Vec<f64>),
    Vent,
    Tare,
    Stop,
}

/// The next duty frame for the device.
enum DutyCommand {
    Set(Vec<f64>),
    Vent,
}

/// Counters of the vents a device did by itself (see `PsocLink::counters`).
#[derive(Clone, Copy, Default)]
struct DeviceVents {
    watchdog: u64,
    overpressure: u64,
    reconnects: u64,
}

impl DeviceVents {
    fn of(c: &LinkCounters) -> Self {
        DeviceVents {
            watchdog: c.faults_watchdog,
            overpressure: c.faults_overpressure,
            reconnects: c.reconnects,
        }
    }
}

/// A duty schedule run on the sampler thread at every tick, after the row
/// is fused: `(tick, now_ns, row values) -> Some(duties)` to command. Its
/// duties go through the same validation and clamp as `set_duty` (refused
/// ones are reported in `stats().errors`). This is how virtual-time runs
/// actuate the rig in lockstep with the ticks, where Python could not keep up.
/// A vent (requested, or the device's own) turns it off for the rest of the
/// run: it is never called again, even after `set_duty` lifts the latch.
pub type Controller = Box<dyn FnMut(u64, u64, &[f64]) -> Option<Vec<f64>> + Send>;

/// A sampler assembled but not started.
pub struct Sampler {
    controller: Option<Controller>,
    link: Option<PsocLink>,
    sources: Vec<Box<dyn Source>>,
    clock: Arc<dyn Clock>,
    config: SamplerConfig,
    columns: Vec<String>,
    source_names: Vec<String>,
}

impl Sampler {
    /// Assemble from parts: an optional device session, other sources, a
    /// clock. The column order is fixed here: device channels, then each
    /// source's, each prefixed with its source name (`psoc.pressure0_kpa`).
    pub fn with_parts(
        link: Option<PsocLink>,
        sources: Vec<Box<dyn Source>>,
        clock: Arc<dyn Clock>,
        config: SamplerConfig,
    ) -> Result<Sampler, SamplerError> {
        if !(1.0..=1000.0).contains(&config.rate_hz) {
            return Err(SamplerError::Config(format!(
                "rate_hz = {} is outside 1..=1000",
                config.rate_hz
            )));
        }
        if config.buffer_rows == 0 {
            return Err(SamplerError::Config(
                "buffer_rows must be at least 1".into(),
            ));
        }
        let mut columns = Vec::new();
        let mut source_names = Vec::new();
        let mut add = |source: &dyn Source| {
            source_names.push(source.name().to_string());
            columns.extend(
                source
                    .channels()
                    .iter()
                    .map(|c| format!("{}.{}", source.name(), c)),
            );
        };
        if let Some(link) = &link {
            add(link);
        }
        for s in &sources {
            add(s.as_ref());
        }
        let mut unique = source_names.clone();
        unique.sort();
        unique.dedup();
        if unique.len() != source_names.len() {
            return Err(SamplerError::Config(format!(
                "source names must be unique: {source_names:?}"
            )));
        }
        Ok(Sampler {
            controller: None,
            link,
            sources,
            clock,
            config,
            columns,
            source_names,
        })
    }

    /// Run `controller` on the sampler thread at every tick (see [`Controller`]).
    pub fn with_controller(mut self, controller: Controller) -> Self {
        self.controller = Some(controller);
        self
    }

    pub fn columns(&self) -> &[String] {
        &self.columns
    }
    pub fn source_names(&self) -> &[String] {
        &self.source_names
    }
    pub fn link(&self) -> Option<&PsocLink> {
        self.link.as_ref()
    }

    /// Start the device stream (VENT, START, atmosphere) and the thread.
    pub fn start(mut self) -> Result<SamplerHandle, SamplerError> {
        let period_ns = 1e9 / self.config.rate_hz;
        if let Some(link) = self.link.as_mut() {
            let board_max = link.info().max_rate_hz.max(1);
            let rate = self.config.device_rate_hz.unwrap_or_else(|| {
                self.config
                    .rate_hz
                    .ceil()
                    .max(100.0)
                    .min(f64::from(board_max)) as u16
            });
            link.start_stream(rate, &*self.clock)?;
        }
        let shared = Arc::new(Shared {
            buffer: Mutex::new(Buffered {
                batch: Batch::default(),
                running: true,
            }),
            ready: Condvar::new(),
            stats: Mutex::new((
                SamplerStats {
                    running: true,
                    ..SamplerStats::default()
                },
                Jitter::new(),
            )),
        });
        let (commands, inbox) = mpsc::channel();
        let stale_after_ns = self
            .config
            .stale_after
            .map(|d| d.as_nanos() as f64)
            .unwrap_or((2.0 * period_ns).max(50e6));
        let n_channels = self.link.as_ref().map(|l| l.n_channels());
        let atmospheric_kpa = self
            .link
            .as_ref()
            .map(|l| l.model().atmospheric_kpa()[..l.n_channels()].to_vec());
        // Faults before the thread starts (during start_stream) are not news to it.
        let device_vents_seen = self
            .link
            .as_ref()
            .map_or_else(DeviceVents::default, |l| DeviceVents::of(l.counters()));
        let worker = Worker {
            controller: self.controller,
            link: self.link,
            sources: self.sources,
            clock: self.clock,
            config: self.config,
            period_ns,
            stale_after_ns,
            n_values: self.columns.len(),
            shared: shared.clone(),
            inbox,
            pending_duty: None,
            vent_latch: None,
            device_vents_seen,
            watchdog_bit: false,
            ticks: 0,
            overruns: 0,
            dropped_rows: 0,
            timer_slack_reduced: false,
            realtime: false,
            errors: Vec::new(),
        };
        let thread = std::thread::Builder::new()
            .name("psg-sampler".into())
            .spawn(move || worker.run())
            .map_err(|e| SamplerError::Config(format!("cannot spawn the sampler thread: {e}")))?;
        Ok(SamplerHandle {
            shared,
            commands,
            thread: Mutex::new(Some(thread)),
            atmospheric_kpa,
            columns: self.columns,
            source_names: self.source_names,
            n_channels,
        })
    }
}

/// The running sampler. Dropping it stops it.
pub struct SamplerHandle {
    shared: Arc<Shared>,
    commands: Sender<Command>,
    thread: Mutex<Option<JoinHandle<()>>>,
    atmospheric_kpa: Option<Vec<f64>>,
    columns: Vec<String>,
    source_names: Vec<String>,
    n_channels: Option<usize>,
}

impl SamplerHandle {
    pub fn columns(&self) -> &[String] {
        &self.columns
    }
    pub fn source_names(&self) -> &[String] {
        &self.source_names
    }
    pub fn is_running(&self) -> bool {
        self.lock_buffer().running
    }
    /// The gauge reference in use, kPa absolute per channel (device only).
    pub fn atmospheric_kpa(&self) -> Option<&[f64]> {
        self.atmospheric_kpa.as_deref()
    }

    /// Queue duties for the next tick. Refused (nothing queued) when any is
    /// NaN, negative, above 1, or the count is wrong; the sampler thread
    /// clamps to the safe maximum before sending.
    pub fn set_duty(&self, duties: Vec<f64>) -> Result<(), SamplerError> {
        let n = self.n_channels.ok_or(SamplerError::NoDevice)?;
        validate_duties(&duties, n)?;
        self.commands
            .send(Command::SetDuty(duties))
            .map_err(|_| SamplerError::NotRunning)
    }

    /// Vent every channel at the next tick and hold them vented (a
    /// controller is turned off) until the next `set_duty`.
    pub fn vent(&self) -> Result<(), SamplerError> {
        self.n_channels.ok_or(SamplerError::NoDevice)?;
        self.commands
            .send(Command::Vent)
            .map_err(|_| SamplerError::NotRunning)
    }

    /// Tare (bias) every source that can be tared, at the next tick: the load
    /// cell's present load becomes its zero. Each sent bias counts in that
    /// source's `tares`; call it with the fingers vented and at rest.
    pub fn tare(&self) -> Result<(), SamplerError> {
        self.commands
            .send(Command::Tare)
            .map_err(|_| SamplerError::NotRunning)
    }

    /// Take every buffered row, waiting up to `timeout` for at least one
    /// (`None` = until a row arrives or the sampler stops). An empty batch
    /// means timeout or stopped.
    pub fn read(&self, timeout: Option<Duration>) -> Batch {
        let mut buffered = self.lock_buffer();
        let deadline = timeout.map(|t| std::time::Instant::now() + t);
        while buffered.batch.is_empty() && buffered.running {
            buffered = match deadline {
                None => self
                    .shared
                    .ready
                    .wait(buffered)
                    .unwrap_or_else(|p| p.into_inner()),
                Some(d) => {
                    let now = std::time::Instant::now();
                    if now >= d {
                        break;
                    }
                    self.shared
                        .ready
                        .wait_timeout(buffered, d - now)
                        .unwrap_or_else(|p| p.into_inner())
                        .0
                }
            };
        }
        std::mem::take(&mut buffered.batch)
    }

    /// A snapshot of the statistics.
    pub fn stats(&self) -> SamplerStats {
        let guard = self.shared.stats.lock().unwrap_or_else(|p| p.into_inner());
        let (stats, jitter) = &*guard;
        let mut out = stats.clone();
        out.p50_ms = jitter.quantile_ms(0.50);
        out.p99_ms = jitter.quantile_ms(0.99);
        out.max_ms = if jitter.count == 0 {
            f64::NAN
        } else {
            jitter.max_ns as f64 / 1e6
        };
        out
    }

    /// Stop the thread (it vents and stops the device) and join it.
    /// Rows still buffered stay readable.
    pub fn stop(&self) {
        let _ = self.commands.send(Command::Stop);
        let thread = self.thread.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(thread) = thread {
            let _ = thread.join();
        }
        self.lock_buffer().running = false;
        self.shared.ready.notify_all();
    }

    fn lock_buffer(&self) -> std::sync::MutexGuard<'_, Buffered> {
        self.shared.buffer.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Drop for SamplerHandle {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Longest single sleep on a real clock, so that `stop()` is answered
/// promptly even at 1 Hz (the deadline stays absolute).
const SLEEP_SLICE_NS: u64 = 50_000_000;
const MAX_ERRORS: usize = 64;

/// Everything the sampler thread owns.
struct Worker {
    controller: Option<Controller>,
    link: Option<PsocLink>,
    sources: Vec<Box<dyn Source>>,
    clock: Arc<dyn Clock>,
    config: SamplerConfig,
    period_ns: f64,
    stale_after_ns: f64,
    n_values: usize,
    shared: Arc<Shared>,
    inbox: Receiver<Command>,
    pending_duty: Option<DutyCommand>,
    /// Set while the device is held vented; only a `set_duty` clears it.
    vent_latch: Option<VentReason>,
    /// The link's counts of device-side vents already acted on.
    device_vents_seen: DeviceVents,
    /// The previous row carried the device's watchdog bit.
    watchdog_bit: bool,
    /// Counters since start, published after every tick.
    ticks: u64,
    overruns: u64,
    dropped_rows: u64,
    timer_slack_reduced: bool,
    realtime: bool,
    /// Errors since the last publish.
    errors: Vec<String>,
}

impl Worker {
    fn deadline(&self, start: u64, tick: u64) -> u64 {
        start + (tick as f64 * self.period_ns).round() as u64
    }

    fn run(mut self) {
        if self.config.reduce_timer_slack {
            self.timer_slack_reduced = reduce_timer_slack();
        }
        if let (Some(priority), false) = (self.config.realtime_priority, self.clock.is_virtual()) {
            self.realtime = request_realtime(priority);
        }
        let start = self.clock.now_ns();
        let mut tick: u64 = 0;
        let mut skipped_before = false;
        'ticks: loop {
            let due = self.deadline(start, tick);
            // Sleep to the absolute deadline, in slices on a real clock so
            // that a stop command is seen promptly.
            loop {
                if self.take_commands() {
                    break 'ticks;
                }
                let now = self.clock.now_ns();
                if now >= due {
                    break;
                }
                let until = if self.clock.is_virtual() {
                    due
                } else {
                    due.min(now + SLEEP_SLICE_NS)
                };
                self.clock.sleep_until(until);
            }
            let wake = self.clock.now_ns();
            let lateness = wake - due;
            if wake >= self.deadline(start, tick + 1) {
                // More than a period late (a stall, a slow source): skip this
                // tick and every other passed one, and sleep to the next
                // future deadline. Never bunch rows to catch up.
                let mut next = ((wake - start) as f64 / self.period_ns).floor() as u64;
                while self.deadline(start, next) <= wake {
                    next += 1;
                }
                self.overruns += next - tick;
                self.publish_stats(tick, Some(lateness));
                tick = next;
                skipped_before = true;
                continue;
            }
            let (row, bits) = self.tick(tick, wake, skipped_before);
            self.latch_device_vent(bits);
            if let Some(controller) = self.controller.as_mut() {
                if let Some(duties) = controller(tick, wake, &row) {
                    let n = self.link.as_ref().map_or(0, |l| l.n_channels());
                    match validate_duties(&duties, n) {
                        Ok(()) => self.pending_duty = Some(DutyCommand::Set(duties)),
                        Err(e) => self.note_error(format!("controller at tick {tick}: {e}")),
                    }
                }
            }
            // Commands that came in during the tick win over the controller's
            // duties: a vent asked for now goes out now.
            if self.take_commands() {
                break 'ticks;
            }
            self.send_commands(wake);
            self.publish_stats(tick, Some(lateness));
            skipped_before = false;
            tick += 1;
            if self.config.max_ticks.is_some_and(|max| self.ticks >= max) {
                break;
            }
        }
        let now = self.clock.now_ns();
        if let Some(link) = self.link.as_mut() {
            link.shutdown(now);
            if self.clock.is_virtual() {
                // Let the emulated device take in VENT and STOP.
                self.clock.sleep_until(now + 1_000_000);
                let _ = link.poll(self.clock.now_ns());
            }
        }
        self.publish_stats(tick.saturating_sub(1), None);
        self.shared
            .stats
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .0
            .running = false;
        let mut buffered = self.shared.buffer.lock().unwrap_or_else(|p| p.into_inner());
        buffered.running = false;
        drop(buffered);
        self.shared.ready.notify_all();
    }

    /// Drain the command queue; true when asked to stop.
    fn take_commands(&mut self) -> bool {
        loop {
            match self.inbox.try_recv() {
                Ok(Command::SetDuty(d)) => {
                    // The user's explicit command is the only way out of a vent.
                    self.vent_latch = None;
                    self.pending_duty = Some(DutyCommand::Set(d));
                }
                Ok(Command::Vent) => self.latch_vent(VentReason::Requested),
                Ok(Command::Tare) => self.tare_sources(),
                Ok(Command::Stop) | Err(TryRecvError::Disconnected) => return true,
                Err(TryRecvError::Empty) => return false,
            }
        }
    }

    /// Vent at this tick, hold it, and turn the controller off for good.
    fn latch_vent(&mut self, reason: VentReason) {
        self.vent_latch = Some(reason);
        self.pending_duty = Some(DutyCommand::Vent);
        self.controller = None;
    }

    /// Latch a vent the device did by itself: a FAULT that vented it
    /// (watchdog, overpressure), a reconnect (a board that reappears is
    /// vented), or the rising edge of the SAMPLE watchdog bit should the FAULT
    /// frame itself be lost. Duties queued before it are void.
    fn latch_device_vent(&mut self, row_bits: u32) {
        let Some(link) = self.link.as_ref() else {
            return;
        };
        let now = DeviceVents::of(link.counters());
        let seen = std::mem::replace(&mut self.device_vents_seen, now);
        let watchdog_bit = row_bits & row_flags::WATCHDOG != 0;
        let rising = watchdog_bit && !std::mem::replace(&mut self.watchdog_bit, watchdog_bit);
        let reason = if now.reconnects > seen.reconnects {
            VentReason::Reconnected
        } else if now.overpressure > seen.overpressure {
            VentReason::DeviceOverpressure
        } else if now.watchdog > seen.watchdog || rising {
            VentReason::DeviceWatchdog
        } else {
            return;
        };
        self.latch_vent(reason);
    }

    /// Poll every source and fuse one row; returns the row's values and flags.
    fn tick(&mut self, tick: u64, wake: u64, skipped_before: bool) -> (Vec<f64>, u32) {
        let n_sources = self.sources.len() + usize::from(self.link.is_some());
        let mut values = Vec::with_capacity(self.n_values);
        let mut ages = Vec::with_capacity(n_sources);
        let mut row = if skipped_before {
            row_flags::AFTER_OVERRUN
        } else {
            0
        };
        let mut device_us = f64::NAN;
        let mut index = 0;
        let mut errors = Vec::new();
        let stale_after_ns = self.stale_after_ns;
        let mut fuse = |source: &mut dyn Source, index: usize, device_us: Option<&mut f64>| {
            let polled = source.poll(wake);
            if let Err(e) = &polled {
                if matches!(e, SourceError::Disconnected { .. }) {
                    row |= row_flags::DISCONNECTED;
                } else {
                    errors.push(format!("{}: {e}", source.name()));
                }
            }
            let stale_bit = 1u32 << (row_flags::STALE_SOURCE_BASE + index.min(15) as u32);
            match source.latest() {
                Some(reading) => {
                    let age_ns = wake.saturating_sub(reading.host_ns) as f64;
                    ages.push(age_ns / 1e6);
                    if age_ns > stale_after_ns || polled.is_err() {
                        row |= row_flags::STALE | stale_bit;
                    }
                    values.extend_from_slice(&reading.values);
                    row |= map_reading_flags(reading.flags);
                    if let (Some(slot), Some(us)) = (device_us, reading.device_us) {
                        *slot = us as f64;
                    }
                }
                None => {
                    ages.push(f64::NAN);
                    values.extend(std::iter::repeat_n(f64::NAN, source.channels().len()));
                    row |= row_flags::MISSING | stale_bit;
                }
            }
        };
        if let Some(link) = self.link.as_mut() {
            fuse(link, index, Some(&mut device_us));
            index += 1;
        }
        for source in self.sources.iter_mut() {
            // Without a device, the first source's own timestamp is the row's.
            let slot = if index == 0 {
                Some(&mut device_us)
            } else {
                None
            };
            fuse(source.as_mut(), index, slot);
            index += 1;
        }
        for e in errors {
            self.note_error(e);
        }
        if values.iter().any(|v| v.is_nan()) {
            row |= row_flags::PARTIAL;
        }
        self.ticks += 1;
        let mut buffered = self.shared.buffer.lock().unwrap_or_else(|p| p.into_inner());
        if buffered.batch.len() >= self.config.buffer_rows {
            drop(buffered);
            self.dropped_rows += 1;
            return (values, row);
        }
        let batch = &mut buffered.batch;
        batch.tick.push(tick);
        batch.host_time_s.push(wake as f64 / 1e9);
        batch.device_time_us.push(device_us);
        batch.values.extend_from_slice(&values);
        batch.ages_ms.extend_from_slice(&ages);
        batch.flags.push(row);
        drop(buffered);
        self.shared.ready.notify_all();
        (values, row)
    }

    /// The latest commanded duties, or a heartbeat when nothing else went
    /// out for `heartbeat_interval`.
    fn send_commands(&mut self, now: u64) {
        let Some(link) = self.link.as_mut() else {
            return;
        };
        let result = match self.pending_duty.take() {
            Some(DutyCommand::Vent) => link.vent(now),
            Some(DutyCommand::Set(d)) => link.set_duty(&d, now),
            None if self.config.heartbeat
                && now.saturating_sub(link.last_sent_ns()) + self.period_ns as u64 / 2
                    >= self.config.heartbeat_interval.as_nanos() as u64 =>
            {
                link.heartbeat(now)
            }
            None => Ok(()),
        };
        match result {
            Ok(()) | Err(PsocError::Disconnected { .. }) => {}
            Err(e) => self.note_error(format!("psoc: {e}")),
        }
    }

    fn note_error(&mut self, error: String) {
        self.errors.push(error);
    }

    /// Send each tareable source its bias command; failures are reported errors.
    fn tare_sources(&mut self) {
        let failed: Vec<String> = self
            .sources
            .iter_mut()
            .filter_map(|s| s.tare().err().map(|e| format!("{}: tare: {e}", s.name())))
            .collect();
        self.errors.extend(failed);
    }

    /// Copy this tick's counters into the shared snapshot (no allocation
    /// in the steady state; percentiles are computed by the reader).
    fn publish_stats(&mut self, tick: u64, lateness_ns: Option<u64>) {
        let mut guard = self.shared.stats.lock().unwrap_or_else(|p| p.into_inner());
        let (shared, jitter) = &mut *guard;
        if let Some(l) = lateness_ns {
            jitter.record(l);
            shared.last_lateness_ms = l as f64 / 1e6;
        }
        shared.ticks = self.ticks;
        shared.overruns = self.overruns;
        shared.dropped_rows = self.dropped_rows;
        shared.last_tick = tick;
        shared.timer_slack_reduced = self.timer_slack_reduced;
        shared.realtime = self.realtime;
        shared.vent_latch = self.vent_latch;
        shared.controller_active = self.controller.is_some();
        let mut i = 0;
        if let Some(link) = self.link.as_mut() {
            set_source_stats(&mut shared.sources, i, link.name(), link.stats());
            i += 1;
            shared.link = Some(link.counters().clone());
            for event in link.drain_events() {
                push_bounded(&mut shared.events, event);
            }
        }
        for source in &self.sources {
            set_source_stats(&mut shared.sources, i, source.name(), source.stats());
            i += 1;
        }
        for error in self.errors.drain(..) {
            push_bounded(&mut shared.errors, error);
        }
    }
}

fn set_source_stats(
    all: &mut Vec<(String, SourceStats)>,
    i: usize,
    name: &str,
    stats: SourceStats,
) {
    match all.get_mut(i) {
        Some(slot) => slot.1 = stats,
        None => all.push((name.to_string(), stats)),
    }
}

fn push_bounded<T>(list: &mut Vec<T>, item: T) {
    if list.len() >= MAX_ERRORS {
        list.remove(0);
    }
    list.push(item);
}

/// Source reading bits → row bits.
fn map_reading_flags(bits: u32) -> u32 {
    let mut row = 0;
    if bits & flags::SATURATED != 0 {
        row |= row_flags::SATURATED;
    }
    if bits & flags::VENTED != 0 {
        row |= row_flags::VENTED;
    }
    if bits & flags::FAULT != 0 {
        row |= row_flags::FAULT;
    }
    if bits & flags::WATCHDOG != 0 {
        row |= row_flags::WATCHDOG;
    }
    if bits & flags::MISSING != 0 {
        row |= row_flags::PARTIAL;
    }
    row
}
