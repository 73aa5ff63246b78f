//! The sampler thread: sleeps to absolute deadlines, fuses one row per
//! tick, runs the controller and sends the device its commands.
use std::sync::mpsc::{Receiver, TryRecvError};
use std::sync::Arc;

use crate::clock::{reduce_timer_slack, request_realtime, Clock};
use crate::psoc::{validate_duties, PsocError, PsocLink};
use crate::source::{Source, SourceError};

use super::config::SamplerConfig;
use super::latch::{DeviceVents, VentReason};
use super::row_flags::{self, map_reading_flags};
use super::shared::{Command, DutyCommand, Shared};
use super::stats::{push_bounded, set_source_stats};

/// A duty schedule run on the sampler thread at every tick, after the row
/// is fused: `(tick, now_ns, row values) -> Some(duties)` to command. Its
/// duties go through the same validation and clamp as `set_duty` (refused
/// ones are reported in `stats().errors`). This is how virtual-time runs
/// actuate the rig in lockstep with the ticks, where Python could not keep up.
/// A vent (requested, or the device's own) turns it off for the rest of the
/// run: it is never called again, even after `set_duty` lifts the latch.
pub type Controller = Box<dyn FnMut(u64, u64, &[f64]) -> Option<Vec<f64>> + Send>;

/// Longest single sleep on a real clock, so that `stop()` is answered
/// promptly even at 1 Hz (the deadline stays absolute).
const SLEEP_SLICE_NS: u64 = 50_000_000;

/// Everything the sampler thread owns.
pub(super) struct Worker {
    pub(super) controller: Option<Controller>,
    pub(super) link: Option<PsocLink>,
    pub(super) sources: Vec<Box<dyn Source>>,
    pub(super) clock: Arc<dyn Clock>,
    pub(super) config: SamplerConfig,
    pub(super) period_ns: f64,
    pub(super) stale_after_ns: f64,
    pub(super) n_values: usize,
    pub(super) shared: Arc<Shared>,
    pub(super) inbox: Receiver<Command>,
    pub(super) pending_duty: Option<DutyCommand>,
    /// Set while the device is held vented; only a `set_duty` clears it.
    pub(super) vent_latch: Option<VentReason>,
    /// The link's counts of device-side vents already acted on.
    pub(super) device_vents_seen: DeviceVents,
    /// Vents the device did by itself since start (published in the stats).
    pub(super) device_vents: u64,
    /// The previous row carried the device's watchdog bit.
    pub(super) watchdog_bit: bool,
    /// Counters since start, published after every tick.
    pub(super) ticks: u64,
    pub(super) overruns: u64,
    pub(super) dropped_rows: u64,
    pub(super) timer_slack_reduced: bool,
    pub(super) realtime: bool,
    /// Errors since the last publish.
    pub(super) errors: Vec<String>,
}

impl Worker {
    fn deadline(&self, start: u64, tick: u64) -> u64 {
        start + (tick as f64 * self.period_ns).round() as u64
    }

    pub(super) fn run(mut self) {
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
                Ok(Command::SetDuty(d, reported)) => {
                    // The user's explicit command is the only way out of a vent, but
                    // not out of a device vent the user had not been told of yet: such
                    // a command was decided before the board vented itself.
                    let device_latch = self.vent_latch.is_some_and(|r| r != VentReason::Requested);
                    if device_latch && reported < self.device_vents {
                        self.note_error(format!(
                            "set_duty ignored: the board vented itself ({:?}) before stats() \
                             reported it; read stats() and command again",
                            self.vent_latch.expect("device_latch")
                        ));
                        continue;
                    }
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
        self.device_vents += 1;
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

    /// The latest commanded duties, and a heartbeat when nothing else went
    /// out for `heartbeat_interval`: also when the link refused the duties
    /// (a board that changed across a reconnect), which sent nothing, so the
    /// device's watchdog never starves while the host is alive.
    fn send_commands(&mut self, now: u64) {
        let Some(link) = self.link.as_mut() else {
            return;
        };
        let commanded = match self.pending_duty.take() {
            Some(DutyCommand::Vent) => link.vent(now),
            Some(DutyCommand::Set(d)) => link.set_duty(&d, now),
            None => Ok(()),
        };
        let heartbeat = if self.config.heartbeat
            && now.saturating_sub(link.last_sent_ns()) + self.period_ns as u64 / 2
                >= self.config.heartbeat_interval.as_nanos() as u64
        {
            link.heartbeat(now)
        } else {
            Ok(())
        };
        for result in [commanded, heartbeat] {
            match result {
                Ok(()) | Err(PsocError::Disconnected { .. }) => {}
                Err(e) => self.note_error(format!("psoc: {e}")),
            }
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
        shared.device_vents = self.device_vents;
        let mut i = 0;
        if let Some(link) = self.link.as_mut() {
            set_source_stats(&mut shared.sources, i, link.name(), link.stats());
            i += 1;
            shared.link = Some(link.counters().clone());
            if shared.reference.as_ref().map(|r| r.index) != link.reference().map(|r| r.index) {
                shared.reference = link.reference().cloned(); // only when re-taken: no steady-state allocation
            }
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
