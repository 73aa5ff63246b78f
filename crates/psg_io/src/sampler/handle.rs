//! The running sampler, as the caller holds it.
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::psoc::{validate_duties, AtmosphericReference};

use super::batch::Batch;
use super::error::SamplerError;
use super::shared::{Buffered, Command, Shared};
use super::stats::SamplerStats;

/// The running sampler. Dropping it stops it.
pub struct SamplerHandle {
    pub(super) shared: Arc<Shared>,
    pub(super) commands: Sender<Command>,
    pub(super) thread: Mutex<Option<JoinHandle<()>>>,
    pub(super) atmospheric_kpa: Option<Vec<f64>>,
    pub(super) columns: Vec<String>,
    pub(super) source_names: Vec<String>,
    pub(super) n_channels: Option<usize>,
    /// `device_vents` as last reported by `stats()`.
    pub(super) device_vents_reported: AtomicU64,
    pub(super) reference: Option<AtmosphericReference>,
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

    /// The reference taken at start (None when the calibration configures it).
    pub fn reference(&self) -> Option<&AtmosphericReference> {
        self.reference.as_ref()
    }

    /// Queue duties for the next tick. Refused (nothing queued) when any is
    /// NaN, negative, above 1, or the count is wrong; the sampler thread
    /// clamps to the safe maximum before sending.
    ///
    /// It lifts a vent latch, but a vent the device did by itself only once
    /// `stats()` has reported it: duties sent before the caller could know of
    /// the vent are void (an error in `stats().errors`), so a loop of
    /// `stats()`-check-then-`set_duty` can never re-pressurise a board that
    /// vented itself between the two calls.
    pub fn set_duty(&self, duties: Vec<f64>) -> Result<(), SamplerError> {
        let n = self.n_channels.ok_or(SamplerError::NoDevice)?;
        validate_duties(&duties, n)?;
        let reported = self.device_vents_reported.load(Ordering::Acquire);
        self.commands
            .send(Command::SetDuty(duties, reported))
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
        self.device_vents_reported
            .fetch_max(out.device_vents, Ordering::AcqRel);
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
