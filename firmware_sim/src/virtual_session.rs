//! A whole virtual-time recording session: the board, the load cell and the
//! mocap of one [`VirtualRig`], and the host's sampler with its PSoC link and
//! its RDT / NatNet sources, every one through its real byte path.
//!
//! - PSoC: firmware frames over the in-memory transport (see `virtual_rig`);
//! - load cell: the emulated ATI sensor (`serve::rdt`, unpaced) answers the
//!   host's [`RdtSource`] over UDP on 127.0.0.1;
//! - mocap: the emulated Motive (`serve::natnet`, unpaced) streams NatNet 4.1
//!   to the host's [`NatNetSource`] over UDP on 127.0.0.1.
//!
//! The servers emit from the rig's step hook: every clock advance steps the
//! plant, then each server answers its pending requests and sends one
//! record/frame for that instant, then the sampler polls its sources. Loopback
//! UDP is delivered inside `send_to`, so the host reads what was just sent and
//! nothing waits on wall time.
use std::sync::Arc;

use psg_io::psoc::PsocConfig;
use psg_io::sampler::{Controller, Sampler, SamplerConfig};
use psg_io::source::Source;
use psg_io::sources::rdt::RdtScale;
use psg_io::sources::{NatNetSource, NatNetSourceConfig, RdtSource, RdtSourceConfig};

use crate::config::SimConfig;
use crate::plant::SharedWear;
use crate::serve::natnet::NatNetServer;
use crate::serve::rdt::RdtServer;
use crate::virtual_rig::{VirtualRig, VirtualRunError};

/// What a virtual session carries besides the board.
#[derive(Clone, Debug)]
pub struct VirtualSessionOptions {
    /// Sampler tick rate, Hz.
    pub rate_hz: f64,
    /// The sampler stops by itself after this many ticks.
    pub ticks: u64,
    /// Serve and read the load cell over RDT/UDP.
    pub loadcell: bool,
    /// Serve and read the mocap over NatNet/UDP.
    pub mocap: bool,
    /// Tare the load cell before the first tick: the rig starts vented and
    /// at rest, and the sensor takes the bias request with its first record.
    pub tare: bool,
    /// The host's device session (calibration, pressure limit).
    pub psoc: PsocConfig,
    /// The fingers' wear carried from the run's earlier episodes (and left
    /// here for the next); None: fresh fingers.
    pub wear: Option<SharedWear>,
}

/// Why the session could not be assembled.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VirtualSessionError {
    #[error(transparent)]
    Run(#[from] VirtualRunError),
    #[error("cannot start the virtual-time {what}: {source}")]
    Io {
        what: &'static str,
        source: std::io::Error,
    },
}

impl From<psg_io::source::SourceError> for VirtualSessionError {
    fn from(e: psg_io::source::SourceError) -> Self {
        VirtualSessionError::Run(VirtualRunError::Sampler(e.into()))
    }
}

/// Assemble the rig, its servers and the host's sampler (not started). The
/// servers live in the rig's step hooks, which the sampler's clock owns, so
/// they last exactly as long as the sampler.
pub fn virtual_sampler(
    cfg: &SimConfig,
    seed: u64,
    options: VirtualSessionOptions,
    controller: Option<Controller>,
) -> Result<Sampler, VirtualSessionError> {
    let mut rig = VirtualRig::new(cfg, seed).map_err(VirtualRunError::from)?;
    if let Some(wear) = options.wear.clone() {
        rig.carry_wear(wear);
    }
    let io = |what| move |source| VirtualSessionError::Io { what, source };
    let mut sources: Vec<Box<dyn Source>> = Vec::new();
    if options.loadcell {
        let mut server_cfg = cfg.rdt.clone();
        server_cfg.port = 0;
        server_cfg.paced = false;
        let server = RdtServer::start(server_cfg.clone(), rig.snapshot())
            .map_err(io("RDT load-cell server"))?;
        let mut client = RdtSourceConfig::new(server.addr());
        client.scale = RdtScale {
            counts_per_force: server_cfg.counts_per_force,
            counts_per_torque: server_cfg.counts_per_torque,
        };
        client.adc_rate_hz = server_cfg.adc_rate_hz;
        client.arrival_stamps = false; // virtual clock: wall-clock ages mean nothing
        rig.on_step(Box::new(move |snap| server.emit_for(snap)));
        let mut source = RdtSource::open(client)?;
        if options.tare {
            // Queued behind the streaming request; the sensor zeroes on the
            // load of tick 0, so every record of the run is tared.
            source.bias()?;
        }
        sources.push(Box::new(source));
    }
    if options.mocap {
        let mut server_cfg = cfg.natnet.clone();
        server_cfg.port = 0;
        server_cfg.paced = false;
        server_cfg.markers_per_finger = cfg.finger.markers;
        let server =
            NatNetServer::start(server_cfg, rig.snapshot()).map_err(io("NatNet mocap server"))?;
        let mut client = NatNetSourceConfig::new(server.addr());
        client.models = cfg.n_channels() as u16;
        client.markers_per_model = cfg.finger.markers as u16;
        client.arrival_stamps = false;
        rig.on_step(Box::new(move |snap| server.emit_for(snap)));
        sources.push(Box::new(NatNetSource::open(client)?));
    }
    let link = rig.connect(options.psoc).map_err(VirtualRunError::from)?;
    let config = SamplerConfig {
        rate_hz: options.rate_hz,
        max_ticks: Some(options.ticks),
        // Every row stays until read: a virtual run outpaces its reader.
        buffer_rows: options.ticks as usize + 16,
        reduce_timer_slack: false,
        ..SamplerConfig::default()
    };
    let clock: Arc<dyn psg_io::clock::Clock> = rig.clock();
    let mut sampler =
        Sampler::with_parts(Some(link), sources, clock, config).map_err(VirtualRunError::from)?;
    if let Some(c) = controller {
        sampler = sampler.with_controller(c);
    }
    Ok(sampler)
}
