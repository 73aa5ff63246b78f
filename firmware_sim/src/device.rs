//! The emulated board: the firmware running on the emulated HAL over the
//! plant, advanced in plant time. Links (pty, TCP, in-memory) feed it the
//! host's bytes and take its output; they decide how plant time relates to
//! real time.
use psg_io::protocol::{Info, VERSION};

use crate::config::{Behaviour, ConfigError, SaturatedSensor, SimConfig};
use crate::firmware::emulated_hal::EmulatedHal;
use crate::firmware::{AdcInput, BoardInfo, Firmware, State};
use crate::plant::{Rig, RigSnapshot};

/// A catch-up longer than this is a stall of the emulator's own thread (it
/// steps the plant every millisecond or so), not a pause of the host.
pub const STALL_US: u64 = 50_000;

pub struct Device {
    firmware: Firmware,
    hal: EmulatedHal,
    board: BoardInfo,
    /// Plant time of the first START (fault times count from it).
    first_start_us: Option<u64>,
    saturate: Option<(AdcInput, u64, u64)>,
    saturate_spec: Option<(AdcInput, f64, f64)>,
}

/// ADC counts of `volts` for this board.
fn counts(cfg: &SimConfig, volts: f64) -> u16 {
    let full = f64::from((1u32 << cfg.board.adc_bits) - 1);
    (volts / (f64::from(cfg.board.adc_vref_mv) / 1000.0) * full)
        .round()
        .clamp(0.0, full) as u16
}

/// What the firmware is flashed with for this configuration.
pub fn board_info(cfg: &SimConfig) -> BoardInfo {
    let b = &cfg.board;
    let ps = &cfg.pressure_sensor;
    // The overpressure limit is calibrated at the nominal supply.
    let limit_v =
        b.supply_v * (ps.sensitivity * (cfg.plant.atmosphere_kpa + b.overpressure_kpa) - ps.offset);
    let divider = f64::from(b.supply_divider_milli) / 1000.0;
    BoardInfo {
        info: Info {
            fw_version: b.fw_version,
            protocol_version: VERSION,
            adc_bits: b.adc_bits,
            pwm_bits: 16,
            n_channels: cfg.n_channels() as u8,
            adc_vref_mv: b.adc_vref_mv,
            supply_divider_milli: b.supply_divider_milli,
            pwm_high_mv: b.pwm_high_mv,
            max_rate_hz: b.max_rate_hz,
            watchdog_ms: b.watchdog_ms,
            overpressure_counts: counts(cfg, limit_v),
            serial: b.serial,
        },
        supply_counts_range: (
            counts(cfg, b.supply_min_v / divider),
            counts(cfg, b.supply_max_v / divider),
        ),
    }
}

impl Device {
    /// Power up a board on a rig at rest, at plant time 0.
    pub fn new(cfg: &SimConfig, seed: u64) -> Result<Device, ConfigError> {
        let rig = Rig::new(cfg, seed)?;
        let mut hal = EmulatedHal::new(rig, seed);
        let board = board_info(cfg);
        let firmware = Firmware::new(board, &mut hal);
        let f = &cfg.faults;
        let saturate_spec = f.saturate_at_s.map(|at| {
            let ch = f.saturate_channel;
            let input = match f.saturate_sensor {
                SaturatedSensor::Pressure => AdcInput::Pressure(ch),
                SaturatedSensor::Flex => AdcInput::Flex(ch),
                SaturatedSensor::Monitor => AdcInput::Monitor(ch),
            };
            (input, at, f.saturate_s)
        });
        Ok(Device {
            firmware,
            hal,
            board,
            first_start_us: None,
            saturate: None,
            saturate_spec,
        })
    }

    pub fn info(&self) -> Info {
        self.board.info
    }

    /// Plant time, µs since power-up.
    pub fn now_us(&self) -> u64 {
        self.hal.rig.t_us()
    }

    /// Bytes from the host (they reach the firmware at its next poll).
    pub fn receive(&mut self, bytes: &[u8]) {
        self.hal.rx.extend(bytes);
    }

    /// Run firmware and plant up to plant time `t_us`: the firmware polls at
    /// the current instant (taking in what the host sent) and after every step.
    pub fn advance_to_us(&mut self, t_us: u64) {
        self.advance_receiving(t_us, &[]);
    }

    /// Run to plant time `t_us`, taking in `bytes` the host sent since the
    /// previous call. Normally they reach the firmware at once, as in
    /// [`Device::receive`] then [`Device::advance_to_us`]. After a stall of the
    /// emulator itself (its thread not scheduled for longer than
    /// [`STALL_US`], which a real board never does) the bytes that piled up
    /// were sent while the plant stood still: they are spread evenly over the
    /// catch-up, as a host that kept sending delivered them, so that the
    /// firmware's watchdog does not take the emulator's stall for a silent host.
    pub fn advance_receiving(&mut self, t_us: u64, bytes: &[u8]) {
        let step = self.hal.rig.step_us();
        let steps = t_us.saturating_sub(self.hal.rig.t_us()) / step;
        let spread = steps * step > STALL_US;
        let mut given = if spread { 0 } else { bytes.len() };
        self.receive(&bytes[..given]);
        self.poll();
        for k in 1..=steps {
            self.hal.rig.step();
            if spread {
                let upto = (bytes.len() as u64 * k / steps) as usize;
                self.receive(&bytes[given..upto]);
                given = upto;
            }
            self.poll();
        }
    }

    fn poll(&mut self) {
        self.update_saturation();
        self.firmware.poll(&mut self.hal);
        if self.first_start_us.is_none() && matches!(self.firmware.state(), State::Streaming { .. })
        {
            let t = self.now_us();
            self.first_start_us = Some(t);
            if let Some((input, at, len)) = self.saturate_spec {
                self.saturate = Some((input, t + (at * 1e6) as u64, t + ((at + len) * 1e6) as u64));
            }
        }
    }

    fn update_saturation(&mut self) {
        let now = self.now_us();
        self.hal.saturated = match self.saturate {
            Some((input, from, to)) if now >= from && now < to => Some(input),
            _ => None,
        };
    }

    /// Append the bytes the firmware sent since the last call to `out`.
    pub fn take_output(&mut self, out: &mut Vec<u8>) {
        out.append(&mut self.hal.tx);
    }

    /// Plant time of the first START, if the host has started streaming.
    pub fn first_start_us(&self) -> Option<u64> {
        self.first_start_us
    }

    /// Power-cycle the board (USB unplug of a bus-powered PSoC): the firmware
    /// restarts idle with every duty 0; the rig keeps its physical state and
    /// unsent output is lost.
    pub fn reboot(&mut self) {
        self.hal.tx.clear();
        self.hal.rx.clear();
        self.firmware = Firmware::new(self.board, &mut self.hal);
    }

    pub fn set_behaviour(&mut self, behaviour: Behaviour) {
        self.hal.rig.set_behaviour(behaviour);
    }

    /// Take over the fingers' contact wear from an earlier episode (plant::wear).
    pub fn set_wear(&mut self, wear: &[crate::plant::ContactWear]) {
        self.hal.rig.set_wear(wear);
    }

    pub fn rig(&self) -> &Rig {
        &self.hal.rig
    }

    pub fn firmware(&self) -> &Firmware {
        &self.firmware
    }

    /// What the load cell and mocap measure now.
    pub fn snapshot(&self) -> &RigSnapshot {
        self.hal.rig.snapshot()
    }
}
