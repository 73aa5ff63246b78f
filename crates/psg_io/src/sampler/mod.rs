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
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};

use crate::clock::Clock;
use crate::psoc::PsocLink;
use crate::source::Source;

mod batch;
mod config;
mod error;
mod handle;
mod histogram;
mod latch;
pub mod row_flags;
mod shared;
mod stats;
mod worker;

pub use batch::Batch;
pub use config::SamplerConfig;
pub use error::SamplerError;
pub use handle::SamplerHandle;
pub use latch::VentReason;
pub use stats::SamplerStats;
pub use worker::Controller;

use histogram::Jitter;
use latch::DeviceVents;
use shared::{Buffered, Shared};
use worker::Worker;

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
                    reference: self.link.as_ref().and_then(|l| l.reference().cloned()),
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
        let reference = self.link.as_ref().and_then(|l| l.reference().cloned());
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
            device_vents: 0,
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
            reference,
            device_vents_reported: std::sync::atomic::AtomicU64::new(0),
            columns: self.columns,
            source_names: self.source_names,
            n_channels,
        })
    }
}
