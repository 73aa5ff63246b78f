//! The whole emulated rig in real time: the PSoC board on its pty (and TCP),
//! the load cell on RDT/UDP and on socketcand (Net F/T CAN layout), the mocap
//! on NatNet, all reading one plant through the shared snapshot. Everything
//! binds 127.0.0.1 only.
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use crate::config::{Behaviour, ConfigError, SimConfig};
use crate::device::Device;
use crate::plant::SharedSnapshot;
use crate::serve::natnet::NatNetServer;
use crate::serve::netft_can::NetFtCanServer;
use crate::serve::psoc_runner::{LinkStatus, PsocLinkOptions, PsocRunner};
use crate::serve::rdt::RdtServer;

/// How to start the emulator.
#[derive(Clone, Debug, Default)]
pub struct EmulatorOptions {
    pub config: SimConfig,
    /// Seed of every random stream (noise, faults; fabrication unless the config fixes it).
    pub seed: u64,
    /// Also serve the PSoC link on 127.0.0.1:port (0 = a free port).
    pub tcp_port: Option<u16>,
    /// Stable symlink to the current pty (survives disconnect-and-reappear).
    pub symlink: Option<PathBuf>,
    /// Use the ports of the config (the instruments' standard ones by default)
    /// instead of free ports.
    pub standard_ports: bool,
}

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmulatorError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("cannot start the {what}: {source}")]
    Io {
        what: &'static str,
        source: std::io::Error,
    },
}

/// Where each emulated device can be reached.
#[derive(Clone, Debug)]
pub struct Endpoints {
    pub psoc: LinkStatus,
    pub rdt: String,
    pub socketcand: String,
    pub can_bus: String,
    pub can_base_id: u32,
    pub natnet: String,
}

pub struct Emulator {
    psoc: PsocRunner,
    rdt: Option<RdtServer>,
    can: Option<NetFtCanServer>,
    natnet: Option<NatNetServer>,
    snapshot: SharedSnapshot,
    can_bus: String,
    can_base_id: u32,
}

impl Emulator {
    pub fn start(options: EmulatorOptions) -> Result<Emulator, EmulatorError> {
        let cfg = &options.config;
        cfg.validate()?;
        let device = Device::new(cfg, options.seed)?;
        let snapshot: SharedSnapshot = Arc::new(Mutex::new(device.snapshot().clone()));
        let io = |what| move |source| EmulatorError::Io { what, source };
        let mut rdt_cfg = cfg.rdt.clone();
        let mut can_cfg = cfg.netft_can.clone();
        let mut natnet_cfg = cfg.natnet.clone();
        natnet_cfg.markers_per_finger = cfg.finger.markers;
        if !options.standard_ports {
            rdt_cfg.port = 0;
            can_cfg.port = 0;
            natnet_cfg.port = 0;
        }
        // Real time: the servers pace themselves.
        rdt_cfg.paced = true;
        natnet_cfg.paced = true;
        let rdt =
            RdtServer::start(rdt_cfg, snapshot.clone()).map_err(io("RDT load-cell server"))?;
        let can = NetFtCanServer::start(can_cfg.clone(), snapshot.clone())
            .map_err(io("socketcand load-cell server"))?;
        let natnet =
            NatNetServer::start(natnet_cfg, snapshot.clone()).map_err(io("NatNet mocap server"))?;
        let link = PsocLinkOptions {
            symlink: options.symlink.clone(),
            tcp_port: options.tcp_port,
        };
        let psoc = PsocRunner::start(device, options.seed, link, snapshot.clone())
            .map_err(io("PSoC link"))?;
        Ok(Emulator {
            psoc,
            rdt: Some(rdt),
            can: Some(can),
            natnet: Some(natnet),
            snapshot,
            can_bus: can_cfg.bus,
            can_base_id: can_cfg.base_id,
        })
    }

    pub fn endpoints(&self) -> Endpoints {
        let addr = |a: Option<std::net::SocketAddr>| a.map(|a| a.to_string()).unwrap_or_default();
        Endpoints {
            psoc: self.psoc.status(),
            rdt: addr(self.rdt.as_ref().map(|s| s.addr())),
            socketcand: addr(self.can.as_ref().map(|s| s.addr())),
            can_bus: self.can_bus.clone(),
            can_base_id: self.can_base_id,
            natnet: addr(self.natnet.as_ref().map(|s| s.addr())),
        }
    }

    /// Place (tip) or remove (free) the contact bulb.
    pub fn set_behaviour(&self, behaviour: Behaviour) {
        self.psoc.set_behaviour(behaviour);
    }

    pub fn snapshot(&self) -> SharedSnapshot {
        self.snapshot.clone()
    }

    pub fn psoc(&self) -> &PsocRunner {
        &self.psoc
    }

    /// Stop every server and the board.
    pub fn stop(&mut self) {
        self.psoc.stop();
        if let Some(s) = self.rdt.take() {
            s.stop();
        }
        if let Some(s) = self.can.take() {
            s.stop();
        }
        if let Some(s) = self.natnet.take() {
            s.stop();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop();
    }
}
