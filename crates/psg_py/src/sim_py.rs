//! Emulator bindings: the real-time emulated rig (`Emulator`), a
//! virtual-time `Sampler` through the full byte path with the load cell and
//! mocap (`virtual_sampler`) and the plant alone for benchmarks
//! (`plant_run`). Logic lives in `firmware_sim`.
use std::path::PathBuf;
use std::str::FromStr;

use firmware_sim::emulator::{Emulator, EmulatorOptions};
use firmware_sim::plant::Rig;
use firmware_sim::{Behaviour, DutySchedule, SimConfig};
use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{cfg_err, config_error, new_err, schedule_err, ErrorKind};
use crate::sampler_py::{psoc_config, PySampler};

/// Load the config file (or defaults) with robot, behaviour and faults merged on top.
fn load_config(
    py: Python<'_>,
    config: Option<PathBuf>,
    robot: &str,
    behaviour: &str,
    faults: Option<&Bound<'_, PyDict>>,
) -> PyResult<SimConfig> {
    let mut overrides = serde_json::json!({ "robot": robot, "behaviour": behaviour });
    if let Some(f) = faults {
        let text: String = py.import("json")?.call_method1("dumps", (f,))?.extract()?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| config_error(format!("faults: {e}")))?;
        overrides["faults"] = value;
    }
    // Validate the names here so the error says which argument is wrong.
    firmware_sim::Robot::from_str(robot).map_err(cfg_err)?;
    Behaviour::from_str(behaviour).map_err(cfg_err)?;
    SimConfig::load(config.as_deref(), &overrides).map_err(cfg_err)
}

/// The emulated rig in real time: PSoC on a pty (and TCP), load cell on RDT/UDP
/// and socketcand, mocap on NatNet, all on 127.0.0.1.
#[pyclass(name = "Emulator", module = "psg._psg_io")]
pub struct PyEmulator {
    options: EmulatorOptions,
    running: Option<Emulator>,
}

#[pymethods]
impl PyEmulator {
    #[new]
    #[pyo3(signature = (config=None, *, seed=0, robot="psg", behaviour="free", faults=None, tcp_port=None, symlink=None, standard_ports=false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        config: Option<PathBuf>,
        seed: u64,
        robot: &str,
        behaviour: &str,
        faults: Option<&Bound<'_, PyDict>>,
        tcp_port: Option<u16>,
        symlink: Option<PathBuf>,
        standard_ports: bool,
    ) -> PyResult<Self> {
        let config = load_config(py, config, robot, behaviour, faults)?;
        Ok(PyEmulator {
            options: EmulatorOptions {
                config,
                seed,
                tcp_port,
                symlink,
                standard_ports,
            },
            running: None,
        })
    }

    /// Open the links and start the board and servers (idempotent).
    fn start(&mut self) -> PyResult<()> {
        if self.running.is_none() {
            let emulator = Emulator::start(self.options.clone())
                .map_err(|e| new_err(ErrorKind::Base, e.to_string()))?;
            self.running = Some(emulator);
        }
        Ok(())
    }

    /// Where each device is reached: psoc (pty path), psoc_link, psoc_tcp, rdt,
    /// socketcand, can_bus, can_base_id, natnet, robot, n_channels.
    fn endpoints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let emu = self
            .running
            .as_ref()
            .ok_or_else(|| new_err(ErrorKind::Base, "the emulator is not started"))?;
        let e = emu.endpoints();
        let d = PyDict::new(py);
        d.set_item("psoc", e.psoc.pty)?;
        d.set_item("psoc_link", e.psoc.symlink)?;
        d.set_item("psoc_tcp", e.psoc.tcp)?;
        d.set_item("rdt", e.rdt)?;
        d.set_item("socketcand", e.socketcand)?;
        d.set_item("can_bus", e.can_bus)?;
        d.set_item("can_base_id", e.can_base_id)?;
        d.set_item("natnet", e.natnet)?;
        d.set_item(
            "robot",
            format!("{:?}", self.options.config.robot).to_lowercase(),
        )?;
        d.set_item("n_channels", self.options.config.n_channels())?;
        Ok(d)
    }

    /// Counters of the PSoC link: disconnects, overflowed_bytes and the injected faults.
    fn link_stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let emu = self
            .running
            .as_ref()
            .ok_or_else(|| new_err(ErrorKind::Base, "the emulator is not started"))?;
        let s = emu.psoc().status();
        let d = PyDict::new(py);
        d.set_item("disconnects", s.disconnects)?;
        d.set_item("overflowed_bytes", s.overflowed_bytes)?;
        d.set_item("bytes_sent", s.faults.bytes_in)?;
        d.set_item("corrupted", s.faults.corrupted)?;
        d.set_item("dropped", s.faults.dropped)?;
        d.set_item("stalled", s.faults.stalled)?;
        Ok(d)
    }

    /// Place ("tip") or remove ("free") the contact bulb.
    fn set_behaviour(&mut self, behaviour: &str) -> PyResult<()> {
        let b = Behaviour::from_str(behaviour).map_err(cfg_err)?;
        self.options.config.behaviour = b;
        if let Some(e) = self.running.as_ref() {
            e.set_behaviour(b);
        }
        Ok(())
    }

    /// Stop every server and close the links (idempotent).
    fn stop(&mut self, py: Python<'_>) {
        if let Some(mut e) = self.running.take() {
            py.detach(move || e.stop());
        }
    }

    fn __enter__(mut slf: PyRefMut<'_, Self>) -> PyResult<PyRefMut<'_, Self>> {
        slf.start()?;
        Ok(slf)
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&mut self, py: Python<'_>, _args: &Bound<'_, pyo3::types::PyTuple>) -> bool {
        self.stop(py);
        false
    }
}

/// The (m, N) duty rows of a virtual-time schedule, checked as `set_duty`
/// checks a command (see `firmware_sim::schedule` for when each is in effect).
fn duty_schedule(
    duties: &PyReadonlyArray2<'_, f64>,
    n: usize,
    hold_ticks: u64,
) -> PyResult<DutySchedule> {
    let rows = duties
        .as_array()
        .rows()
        .into_iter()
        .map(|r| r.to_vec())
        .collect();
    DutySchedule::new(rows, n, hold_ticks).map_err(|e| schedule_err(&e))
}

/// A `Sampler` (not started) on a virtual-time rig: the PSoC over the
/// in-memory byte path and, when asked, the load cell (RDT) and the mocap
/// (NatNet) over UDP on 127.0.0.1, their servers stepped with the plant.
/// `duties` (m, N) are commanded on the sampler thread, row `i` in effect
/// from tick `i * hold_ticks` (tick 0 is read vented, before any command);
/// the sampler stops by itself after `ticks` ticks
/// (default `m * hold_ticks`). Read it like a real-time sampler. This is the
/// one virtual-time entry point (`psg.sim.run_virtual` reads it to the end).
#[pyfunction]
#[pyo3(signature = (duties, *, config=None, seed=0, robot="psg", behaviour="free", faults=None, rate_hz=10.0, hold_ticks=1, ticks=None, loadcell=true, mocap=true, max_pressure_kpa=290.0, calibration=None, tare=true, plant_state=None))]
#[allow(clippy::too_many_arguments)]
fn virtual_sampler<'py>(
    py: Python<'py>,
    duties: PyReadonlyArray2<'py, f64>,
    config: Option<PathBuf>,
    seed: u64,
    robot: &str,
    behaviour: &str,
    faults: Option<&Bound<'py, PyDict>>,
    rate_hz: f64,
    hold_ticks: u64,
    ticks: Option<u64>,
    loadcell: bool,
    mocap: bool,
    max_pressure_kpa: f64,
    calibration: Option<PathBuf>,
    tare: bool,
    plant_state: Option<PyRef<'py, PyPlantState>>,
) -> PyResult<PySampler> {
    let cfg = load_config(py, config, robot, behaviour, faults)?;
    let schedule = duty_schedule(&duties, cfg.n_channels(), hold_ticks)?;
    let psoc = psoc_config(calibration.as_deref(), max_pressure_kpa)?;
    let ticks = ticks.unwrap_or(schedule.ticks());
    if ticks == 0 {
        return Err(config_error("ticks must be >= 1"));
    }
    let options = firmware_sim::virtual_session::VirtualSessionOptions {
        rate_hz,
        ticks,
        loadcell,
        mocap,
        tare,
        psoc,
        wear: plant_state.map(|s| s.wear.clone()),
    };
    let controller = schedule.into_controller();
    let sampler = py
        .detach(move || {
            firmware_sim::virtual_session::virtual_sampler(&cfg, seed, options, Some(controller))
        })
        .map_err(|e| new_err(ErrorKind::Base, e.to_string()))?;
    PySampler::from_sampler(py, sampler, rate_hz)
}

/// The plant's state that carries from one episode to the next of a run, as
/// on a real rig: each finger's accumulated contact wear (slide past the bulb,
/// pad softening, flex drift; docs/emulator.md). Pass the same object to every
/// episode's `virtual_sampler`; `reset()` (or a new object) gives fresh fingers.
#[pyclass(name = "PlantState", module = "psg._psg_io")]
pub struct PyPlantState {
    wear: firmware_sim::plant::SharedWear,
}

#[pymethods]
impl PyPlantState {
    #[new]
    fn new() -> Self {
        PyPlantState {
            wear: Default::default(),
        }
    }

    /// Per finger, the contact exposure accrued so far, s at the reference load.
    #[getter]
    fn exposure_s(&self) -> Vec<f64> {
        let wear = self.wear.lock().unwrap_or_else(|p| p.into_inner());
        wear.iter().map(|w| w.exposure_s).collect()
    }

    /// Forget the wear: the next episode starts with fresh fingers.
    fn reset(&self) {
        self.wear.lock().unwrap_or_else(|p| p.into_inner()).clear();
    }

    fn __repr__(&self) -> String {
        format!("PlantState(exposure_s={:?})", self.exposure_s())
    }
}

/// Step the plant alone `steps` times with every regulator commanded at
/// `duty` (0..1 of 5 V); returns the plant time simulated, seconds (benchmark).
#[pyfunction]
#[pyo3(signature = (steps, *, config=None, seed=0, robot="psg", behaviour="free", duty=0.6))]
fn plant_run(
    py: Python<'_>,
    steps: u64,
    config: Option<PathBuf>,
    seed: u64,
    robot: &str,
    behaviour: &str,
    duty: f64,
) -> PyResult<f64> {
    let cfg = load_config(py, config, robot, behaviour, None)?;
    let mut rig = Rig::new(&cfg, seed).map_err(cfg_err)?;
    let volts = duty.clamp(0.0, 1.0) * f64::from(cfg.board.pwm_high_mv) / 1000.0;
    Ok(py.detach(move || {
        for ch in 0..rig.n_channels() {
            rig.set_command_v(ch, volts);
        }
        for _ in 0..steps {
            rig.step();
        }
        rig.t_us() as f64 * 1e-6
    }))
}

/// The shipped default configuration file's text (every key, commented).
#[pyfunction]
fn default_config_toml() -> &'static str {
    include_str!("../../../firmware_sim/config/psg.toml")
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEmulator>()?;
    m.add_class::<PyPlantState>()?;
    m.add_function(wrap_pyfunction!(virtual_sampler, m)?)?;
    m.add_function(wrap_pyfunction!(plant_run, m)?)?;
    m.add_function(wrap_pyfunction!(default_config_toml, m)?)?;
    Ok(())
}
