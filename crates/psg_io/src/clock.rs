//! Time for the sampler: the real monotonic clock, or a virtual one that the
//! emulator steps.
//!
//! ```text
//! pub trait Clock: Send + Sync {
//!     fn now_ns(&self) -> u64;                 // monotonic nanoseconds
//!     fn sleep_until(&self, deadline_ns: u64); // absolute deadline, never relative
//!     fn is_virtual(&self) -> bool { false }
//! }
//! pub struct MonotonicClock;                   // CLOCK_MONOTONIC + clock_nanosleep(TIMER_ABSTIME)
//! pub struct VirtualClock;                     // VirtualClock::new(start_ns) -> Arc<Self>
//! impl VirtualClock { fn on_advance(&self, hook: Box<dyn FnMut(u64) + Send>); fn advance_to(&self, ns); }
//! ```
//!
//! A relative sleep drifts (docs/hardware.md §10: +21 ms per 10 s at 10 Hz), so the
//! only way to wait is to an absolute deadline.
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use nix::errno::Errno;
use nix::sys::time::TimeSpec;
use nix::time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags};

/// A source of monotonic time that can wait until an absolute instant.
pub trait Clock: Send + Sync {
    /// Nanoseconds on this clock's monotonic time line.
    fn now_ns(&self) -> u64;
    /// Return once `now_ns() >= deadline_ns` (immediately if already past).
    fn sleep_until(&self, deadline_ns: u64);
    /// True when time only moves because someone calls `sleep_until`.
    fn is_virtual(&self) -> bool {
        false
    }
}

/// The host's `CLOCK_MONOTONIC` (immune to NTP steps, unlike the wall clock).
#[derive(Clone, Copy, Debug, Default)]
pub struct MonotonicClock;

impl MonotonicClock {
    pub fn new() -> Arc<Self> {
        Arc::new(MonotonicClock)
    }
}

/// Current `CLOCK_MONOTONIC` reading in nanoseconds.
pub fn monotonic_ns() -> u64 {
    // CLOCK_MONOTONIC cannot fail on Linux with a valid clock id.
    let ts = clock_gettime(ClockId::CLOCK_MONOTONIC).expect("CLOCK_MONOTONIC is always available");
    ts.tv_sec() as u64 * 1_000_000_000 + ts.tv_nsec() as u64
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }

    fn sleep_until(&self, deadline_ns: u64) {
        let request = TimeSpec::new(
            (deadline_ns / 1_000_000_000) as _,
            (deadline_ns % 1_000_000_000) as _,
        );
        // With TIMER_ABSTIME a signal-interrupted sleep is simply restarted
        // with the same deadline: no remainder arithmetic, no drift.
        loop {
            match clock_nanosleep(
                ClockId::CLOCK_MONOTONIC,
                ClockNanosleepFlags::TIMER_ABSTIME,
                &request,
            ) {
                Err(Errno::EINTR) => continue,
                _ => return,
            }
        }
    }
}

type AdvanceHook = Box<dyn FnMut(u64) + Send>;

/// Virtual time: it moves only inside `sleep_until`, which jumps `now` to the
/// deadline and then runs every registered hook with the new instant, so that
/// the emulator steps its plant and firmware up to that instant before the
/// sampler polls. Nothing ever sleeps.
///
/// Hooks run on the thread that called `sleep_until` (the sampler thread) and
/// must not call `sleep_until` themselves.
pub struct VirtualClock {
    now: AtomicU64,
    hooks: Mutex<Vec<AdvanceHook>>,
}

impl VirtualClock {
    pub fn new(start_ns: u64) -> Arc<Self> {
        Arc::new(VirtualClock {
            now: AtomicU64::new(start_ns),
            hooks: Mutex::new(Vec::new()),
        })
    }

    /// Register a hook called with the new `now_ns` after every advance.
    pub fn on_advance(&self, hook: AdvanceHook) {
        self.hooks
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(hook);
    }

    /// Move time forward to `ns` (never backwards) and run the hooks.
    pub fn advance_to(&self, ns: u64) {
        let previous = self.now.fetch_max(ns, Ordering::SeqCst);
        if ns <= previous {
            return;
        }
        let mut hooks = self.hooks.lock().unwrap_or_else(|p| p.into_inner());
        for hook in hooks.iter_mut() {
            hook(ns);
        }
    }
}

impl Clock for VirtualClock {
    fn now_ns(&self) -> u64 {
        self.now.load(Ordering::SeqCst)
    }

    fn sleep_until(&self, deadline_ns: u64) {
        self.advance_to(deadline_ns);
    }

    fn is_virtual(&self) -> bool {
        true
    }
}

/// Lower this thread's timer slack to 1 ns (the default 50 µs shows up as
/// sampler jitter, docs/hardware.md §10). Returns false where the kernel refuses.
pub fn reduce_timer_slack() -> bool {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument and touches only
    // the calling thread's scheduling attributes.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) == 0 }
}

/// Put this thread under SCHED_FIFO at `priority` (1-99), so that other
/// busy processes cannot delay its wake-ups. Needs CAP_SYS_NICE or an
/// rtprio limit; returns false (and changes nothing) where refused.
pub fn request_realtime(priority: i32) -> bool {
    let param = libc::sched_param {
        sched_priority: priority.clamp(1, 99),
    };
    // SAFETY: pid 0 = the calling thread; param is a valid sched_param.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    #[test]
    fn monotonic_sleep_until_reaches_the_deadline() {
        let clock = MonotonicClock;
        let deadline = clock.now_ns() + 2_000_000;
        clock.sleep_until(deadline);
        assert!(clock.now_ns() >= deadline);
        // A past deadline returns at once.
        let before = clock.now_ns();
        clock.sleep_until(before - 1_000_000);
        assert!(clock.now_ns() - before < 1_000_000_000);
    }

    #[test]
    fn virtual_time_moves_only_forward_and_runs_hooks() {
        let clock = VirtualClock::new(1_000);
        let calls = Arc::new(AtomicUsize::new(0));
        let seen = Arc::new(AtomicU64::new(0));
        let (c, s) = (calls.clone(), seen.clone());
        clock.on_advance(Box::new(move |now| {
            c.fetch_add(1, Ordering::SeqCst);
            s.store(now, Ordering::SeqCst);
        }));
        assert!(clock.is_virtual());
        clock.sleep_until(5_000);
        assert_eq!(clock.now_ns(), 5_000);
        assert_eq!(seen.load(Ordering::SeqCst), 5_000);
        clock.sleep_until(4_000); // in the past: no move, no hook
        assert_eq!(clock.now_ns(), 5_000);
        assert_eq!(calls.load(Ordering::SeqCst), 1);
    }
}
