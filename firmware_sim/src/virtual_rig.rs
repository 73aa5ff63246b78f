//! Virtual time: the emulator and the host's sampler in lockstep through the
//! full byte path, with no sleeping. The firmware encodes real frames into an
//! in-memory transport; the host's `PsocLink` decodes them. Whenever the
//! sampler's [`VirtualClock`] advances, a hook steps the board and the plant
//! to that instant (host bytes sent before the advance arrive at its start),
//! publishes the [`RigSnapshot`] and runs the peripheral emitters (the load
//! cell and mocap servers' `emit_for`).
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use psg_io::clock::VirtualClock;
use psg_io::psoc::{PsocConfig, PsocError, PsocLink};
use psg_io::transport::{memory_pair, MemoryTransport, Transport};

use crate::config::{Behaviour, ConfigError, SimConfig};
use crate::device::Device;
use crate::plant::{RigSnapshot, SharedSnapshot, SharedWear};

/// Called with the rig's snapshot after every advance (virtual-time peripherals).
pub type StepHook = Box<dyn FnMut(&RigSnapshot) + Send>;

struct State {
    device: Device,
    transport: MemoryTransport,
    hooks: Vec<StepHook>,
    /// Virtual ns at plant time 0.
    epoch_ns: u64,
    /// Where the fingers' wear goes after every advance (carried to the next episode).
    wear_out: Option<SharedWear>,
    buf: Vec<u8>,
}

fn lock(m: &Mutex<State>) -> MutexGuard<'_, State> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A board and rig driven by a virtual clock.
pub struct VirtualRig {
    state: Arc<Mutex<State>>,
    clock: Arc<VirtualClock>,
    snapshot: SharedSnapshot,
    host: Option<MemoryTransport>,
}

impl VirtualRig {
    /// Power up the board at virtual time 0 and attach it to a new virtual clock.
    pub fn new(cfg: &SimConfig, seed: u64) -> Result<VirtualRig, ConfigError> {
        let device = Device::new(cfg, seed)?;
        let (host, transport) = memory_pair();
        let clock = VirtualClock::new(0);
        let snapshot: SharedSnapshot = Arc::new(Mutex::new(device.snapshot().clone()));
        let state = Arc::new(Mutex::new(State {
            device,
            transport,
            hooks: Vec::new(),
            epoch_ns: 0,
            wear_out: None,
            buf: Vec::new(),
        }));
        let (hook_state, hook_snapshot) = (state.clone(), snapshot.clone());
        clock.on_advance(Box::new(move |now_ns| {
            step_to(&hook_state, &hook_snapshot, now_ns)
        }));
        Ok(VirtualRig {
            state,
            clock,
            snapshot,
            host: Some(host),
        })
    }

    /// The clock to give the host's sampler (and its sources).
    pub fn clock(&self) -> Arc<VirtualClock> {
        self.clock.clone()
    }

    /// The latest-value snapshot the peripheral sources may read.
    pub fn snapshot(&self) -> SharedSnapshot {
        self.snapshot.clone()
    }

    /// The host's end of the byte path (once).
    pub fn take_host_transport(&mut self) -> Option<MemoryTransport> {
        self.host.take()
    }

    /// Open the host's device session over the in-memory byte path (the
    /// handshake runs in virtual time).
    pub fn connect(&mut self, config: PsocConfig) -> Result<PsocLink, PsocError> {
        let host = self.host.take().ok_or_else(|| PsocError::Protocol {
            port: "memory".into(),
            detail: "the virtual rig's host end is already taken".into(),
        })?;
        let clock = self.clock.clone();
        PsocLink::with_transport(Box::new(host), None, config, clock.as_ref())
    }

    /// Run `hook` with the snapshot after every advance (virtual-time peripheral servers).
    pub fn on_step(&self, hook: StepHook) {
        lock(&self.state).hooks.push(hook);
    }

    pub fn set_behaviour(&self, behaviour: Behaviour) {
        lock(&self.state).device.set_behaviour(behaviour);
    }

    /// Carry the fingers' wear across episodes (plant::wear): start from what
    /// `shared` holds (an earlier episode's rig left it there) and keep it up
    /// to date after every advance. Call before the first advance. Without
    /// `wear.carry_across_episodes` in the config this does nothing: every
    /// episode's rig starts fresh.
    pub fn carry_wear(&self, shared: SharedWear) {
        let mut s = lock(&self.state);
        if !s.device.rig().config().wear.carry_across_episodes {
            return;
        }
        let wear = shared.lock().unwrap_or_else(|p| p.into_inner()).clone();
        s.device.set_wear(&wear);
        s.wear_out = Some(shared);
    }

    /// Run `f` on the device (tests, diagnostics).
    pub fn with_device<R>(&self, f: impl FnOnce(&Device) -> R) -> R {
        f(&lock(&self.state).device)
    }
}

/// The clock hook: bring the board to `now_ns` through the byte path.
fn step_to(state: &Mutex<State>, snapshot: &SharedSnapshot, now_ns: u64) {
    let mut guard = lock(state);
    let s = &mut *guard;
    let mut chunk = [0u8; 4096];
    while let Ok(n @ 1..) = s.transport.read(&mut chunk, Duration::ZERO) {
        s.device.receive(&chunk[..n]);
    }
    let t_us = now_ns.saturating_sub(s.epoch_ns) / 1000;
    s.device.advance_to_us(t_us);
    s.buf.clear();
    s.device.take_output(&mut s.buf);
    if !s.buf.is_empty() {
        // The host end going away ends the session; nothing to deliver to.
        let _ = s.transport.write_all(&s.buf);
    }
    if let Some(out) = &s.wear_out {
        let mut out = out.lock().unwrap_or_else(|p| p.into_inner());
        out.clear();
        out.extend_from_slice(s.device.rig().wear());
    }
    let snap = s.device.snapshot();
    snapshot
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone_from(snap);
    for hook in s.hooks.iter_mut() {
        hook(snap);
    }
}

/// A finished virtual-time run.
pub struct VirtualRun {
    pub columns: Vec<String>,
    pub batch: psg_io::sampler::Batch,
    pub stats: psg_io::sampler::SamplerStats,
}

/// Why a virtual-time run failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VirtualRunError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Device(#[from] PsocError),
    #[error(transparent)]
    Sampler(#[from] psg_io::sampler::SamplerError),
}

impl VirtualRig {
    /// Run `ticks` sampler ticks at `rate_hz` through the byte path, with
    /// `controller` commanding duties at each tick (after that tick's row),
    /// plus any `sources` (virtual-time load cell / mocap clients) and
    /// `on_step` emitters already registered. Returns every row.
    pub fn run(
        mut self,
        rate_hz: f64,
        ticks: u64,
        controller: Option<psg_io::sampler::Controller>,
        sources: Vec<Box<dyn psg_io::source::Source>>,
    ) -> Result<VirtualRun, VirtualRunError> {
        use psg_io::sampler::{Batch, Sampler, SamplerConfig};
        let link = self.connect(PsocConfig::default())?;
        let config = SamplerConfig {
            rate_hz,
            max_ticks: Some(ticks),
            buffer_rows: ticks as usize + 16,
            reduce_timer_slack: false,
            ..SamplerConfig::default()
        };
        let clock: Arc<dyn psg_io::clock::Clock> = self.clock.clone();
        let mut sampler = Sampler::with_parts(Some(link), sources, clock, config)?;
        if let Some(c) = controller {
            sampler = sampler.with_controller(c);
        }
        let columns = sampler.columns().to_vec();
        let handle = sampler.start()?;
        let mut batch = Batch::default();
        loop {
            let part = handle.read(None);
            if part.is_empty() && !handle.is_running() {
                break;
            }
            append(&mut batch, part);
        }
        handle.stop();
        append(&mut batch, handle.read(Some(Duration::ZERO)));
        let stats = handle.stats();
        Ok(VirtualRun {
            columns,
            batch,
            stats,
        })
    }
}

fn append(into: &mut psg_io::sampler::Batch, mut part: psg_io::sampler::Batch) {
    into.tick.append(&mut part.tick);
    into.host_time_s.append(&mut part.host_time_s);
    into.device_time_us.append(&mut part.device_time_us);
    into.values.append(&mut part.values);
    into.ages_ms.append(&mut part.ages_ms);
    into.flags.append(&mut part.flags);
}
