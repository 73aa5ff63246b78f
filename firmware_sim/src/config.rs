//! Every parameter of the emulator, read from a TOML file (`config/psg.toml`
//! documents each field). Missing fields take the defaults below, so a partial
//! file works; an unknown key or a bad value is an error that names the key.
use std::path::Path;

use serde::Deserialize;

/// Why a configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// TOML syntax error, unknown key or wrong type (the message names the key and line).
    #[error("config {origin}: {message}")]
    Parse { origin: String, message: String },
    /// A value is outside its valid range.
    #[error("config key `{key}` = {value}: {reason}")]
    Invalid {
        key: &'static str,
        value: String,
        reason: &'static str,
    },
}

/// The rig being emulated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Robot {
    /// The three-finger pneumatic soft gripper.
    #[default]
    Psg,
    /// A single pneumatic soft finger: one channel, planar markers, 2-axis force.
    Psf,
}

impl std::str::FromStr for Robot {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Robot, ConfigError> {
        match s {
            "psg" => Ok(Robot::Psg),
            "psf" => Ok(Robot::Psf),
            _ => Err(ConfigError::Invalid {
                key: "robot",
                value: format!("{s:?}"),
                reason: "expected \"psg\" or \"psf\"",
            }),
        }
    }
}

/// What the fingers do: bend freely, or close on the rigid bulb.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Behaviour {
    /// Free Bending: nothing in the way, grasp force ≈ 0.
    #[default]
    Free,
    /// Tip Contact: a rigid bulb at the gripper centre stops the tips.
    Tip,
}

impl std::str::FromStr for Behaviour {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Behaviour, ConfigError> {
        match s {
            "free" => Ok(Behaviour::Free),
            "tip" => Ok(Behaviour::Tip),
            _ => Err(ConfigError::Invalid {
                key: "behaviour",
                value: format!("{s:?}"),
                reason: "expected \"free\" or \"tip\"",
            }),
        }
    }
}

/// The whole emulator configuration (one table per part of the rig).
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    pub robot: Robot,
    pub behaviour: Behaviour,
    /// Seed of the fabrication spread (per-finger and per-sensor unit
    /// differences); absent = the run seed. Fixing it keeps "the same rig" across noise seeds.
    pub fabrication_seed: Option<u64>,
    pub board: BoardConfig,
    pub plant: PlantConfig,
    pub regulator: RegulatorConfig,
    pub finger: FingerConfig,
    pub contact: ContactConfig,
    /// Non-stationary Tip Contact: slip, softening and flex drift over minutes (plant::wear).
    pub wear: WearConfig,
    /// Rate-independent hysteresis of the bending (plant::hysteresis).
    pub hysteresis: HysteresisConfig,
    pub flex: FlexConfig,
    pub pressure_sensor: PressureSensorConfig,
    pub mocap: MocapConfig,
    pub load_cell: LoadCellConfig,
    pub faults: FaultConfig,
    /// The load cell's RDT/UDP server (serve::rdt).
    pub rdt: crate::serve::rdt::RdtServerConfig,
    /// The load cell's Net F/T CAN layout behind socketcand (serve::netft_can).
    pub netft_can: crate::serve::netft_can::NetFtCanConfig,
    /// The mocap's NatNet server (serve::natnet).
    pub natnet: crate::serve::natnet::NatNetServerConfig,
}

/// The PSoC board as INFO reports it, and its electrical supply.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BoardConfig {
    /// Channels (fingers); absent = 3 for psg, 1 for psf.
    pub n_channels: Option<u8>,
    pub fw_version: [u8; 3],
    pub serial: u32,
    pub adc_bits: u8,
    pub adc_vref_mv: u16,
    pub adc_noise_lsb: f64,
    pub supply_divider_milli: u16,
    pub pwm_high_mv: u16,
    pub max_rate_hz: u16,
    pub watchdog_ms: u16,
    pub overpressure_kpa: f64,
    pub supply_v: f64,
    pub supply_ripple_mv: f64,
    pub supply_ripple_hz: f64,
    pub supply_min_v: f64,
    pub supply_max_v: f64,
}

impl Default for BoardConfig {
    fn default() -> Self {
        BoardConfig {
            n_channels: None,
            fw_version: [0, 1, 0],
            serial: 0x5053_4701,
            adc_bits: 12,
            adc_vref_mv: 5000,
            adc_noise_lsb: 0.5,
            supply_divider_milli: 2000,
            pwm_high_mv: 5000,
            max_rate_hz: 1000,
            watchdog_ms: 500,
            overpressure_kpa: 300.0,
            supply_v: 5.0,
            supply_ripple_mv: 10.0,
            supply_ripple_hz: 50.0,
            supply_min_v: 4.64,
            supply_max_v: 5.36,
        }
    }
}

/// Integration of the physics.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantConfig {
    pub step_us: u32,
    pub atmosphere_kpa: f64,
    pub supply_kpa: f64,
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            step_us: 1000,
            atmosphere_kpa: 101.325,
            supply_kpa: 600.0,
        }
    }
}

/// SMC ITV1030 electro-pneumatic regulator, one per finger.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegulatorConfig {
    pub tau_s: f64,
    pub dead_time_s: f64,
    pub full_scale_kpa: f64,
    pub input_full_scale_v: f64,
    pub min_kpa: f64,
    pub supply_margin_kpa: f64,
    pub deadband_fs: f64,
    pub hysteresis_fs: f64,
    pub gain_error_fs: f64,
    pub monitor_noise_mv: f64,
}

impl Default for RegulatorConfig {
    fn default() -> Self {
        RegulatorConfig {
            tau_s: 0.2,
            dead_time_s: 0.03,
            full_scale_kpa: 500.0,
            input_full_scale_v: 10.0,
            min_kpa: 5.0,
            supply_margin_kpa: 100.0,
            deadband_fs: 0.002,
            hysteresis_fs: 0.005,
            gain_error_fs: 0.01,
            monitor_noise_mv: 2.0,
        }
    }
}

/// PneuNet finger: geometry and bending dynamics.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FingerConfig {
    pub length_mm: f64,
    pub mount_radius_mm: f64,
    pub gain_rad_per_kpa: f64,
    pub stiffening: f64,
    pub natural_hz: f64,
    pub damping_ratio: f64,
    pub creep_fraction: f64,
    pub creep_tau_s: f64,
    pub spread: f64,
    pub markers: usize,
    pub bending_stiffness_nmm_per_rad: f64,
}

impl Default for FingerConfig {
    fn default() -> Self {
        FingerConfig {
            length_mm: 100.0,
            mount_radius_mm: 60.0,
            gain_rad_per_kpa: 0.01306,
            stiffening: 0.1,
            natural_hz: 3.0,
            damping_ratio: 0.7,
            creep_fraction: 0.08,
            creep_tau_s: 1.5,
            spread: 0.05,
            markers: 10,
            bending_stiffness_nmm_per_rad: 600.0,
        }
    }
}

/// The rigid bulb of Tip Contact, centred on the gripper axis, and the
/// compliant contact law of the fingers' soft pads on it (plant::contact).
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactConfig {
    pub bulb_radius_mm: f64,
    pub bulb_depth_mm: f64,
    /// k of F_n = k·δⁿ, N/mmⁿ (δ: indentation, mm).
    pub normal_stiffness: f64,
    /// n of F_n = k·δⁿ (1.5: Hertz).
    pub normal_exponent: f64,
    /// Hunt–Crossley α of F_n = k·δⁿ·(1 + α·δ̇), s/mm.
    pub normal_damping_s_per_mm: f64,
    /// Stick stiffness against tangential slip, N/mm.
    pub tangential_stiffness_n_per_mm: f64,
    /// Coulomb friction coefficient of the pads on the bulb.
    pub friction: f64,
    pub stem_mm: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            bulb_radius_mm: 20.0,
            bulb_depth_mm: 75.0,
            normal_stiffness: 3.0,
            normal_exponent: 1.5,
            normal_damping_s_per_mm: 0.001,
            tangential_stiffness_n_per_mm: 5.0,
            friction: 0.8,
            stem_mm: 40.0,
        }
    }
}

/// Non-stationary Tip Contact (plant::wear): what a soft finger's contact does
/// over minutes. Each finger accrues a contact exposure E (s) at the rate
/// F_n / `exposure_ref_n` while it touches the bulb; slip, pad softening and the
/// flex sensor's drift are saturating functions of E: x(E) = x_max·(1 − e^(−E/τ)).
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WearConfig {
    /// Keep the accumulated exposure from one episode to the next of a run
    /// (a real rig does); false: every episode starts with a fresh finger.
    pub carry_across_episodes: bool,
    /// Normal load at which exposure accrues at 1 s per s of contact, N.
    pub exposure_ref_n: f64,
    /// Final slide of the fingertip along the bulb, mm.
    pub slip_max_mm: f64,
    /// Exposure time constant of that slide, s.
    pub slip_tau_s: f64,
    /// Final loss of the pad's normal stiffness, fraction (Mullins-like softening).
    pub softening_max: f64,
    /// Exposure time constant of the softening, s.
    pub softening_tau_s: f64,
    /// Final rise of the flex sensor's resistance in contact, fraction (baseline drift).
    pub flex_drift_max: f64,
    /// Exposure time constant of the flex drift, s.
    pub flex_drift_tau_s: f64,
}

impl Default for WearConfig {
    fn default() -> Self {
        WearConfig {
            carry_across_episodes: true,
            exposure_ref_n: 6.0,
            slip_max_mm: 42.0,
            slip_tau_s: 6000.0,
            softening_max: 0.25,
            softening_tau_s: 600.0,
            flex_drift_max: 0.05,
            flex_drift_tau_s: 3600.0,
        }
    }
}

/// Rate-independent hysteresis of the bending (plant::hysteresis): a Dahl
/// friction moment of the silicone opposing the bending's motion, a fraction
/// of the pressure moment, that reverses over `switch_rad` of bend.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HysteresisConfig {
    /// Friction moment as a fraction of the pressure moment (0: none).
    pub friction_fraction: f64,
    /// Bend over which the friction moment reverses after a change of direction, rad.
    pub switch_rad: f64,
}

impl Default for HysteresisConfig {
    fn default() -> Self {
        HysteresisConfig {
            friction_fraction: 0.02,
            switch_rad: 0.01,
        }
    }
}

/// Most finger sub-steps per plant step a stiff contact may need.
pub const MAX_CONTACT_SUBSTEPS: u32 = 100;

impl SimConfig {
    /// Finger sub-steps per plant step that keep the stiffest contact mode
    /// resolved (ω·dt ≤ 0.25 at a 200 N grip); 1 for the defaults.
    pub fn contact_substeps(&self) -> u32 {
        let ratio = self.contact_step_ratio(200.0);
        if ratio.is_finite() {
            (ratio / 0.25).ceil().clamp(1.0, f64::from(u32::MAX)) as u32
        } else {
            u32::MAX
        }
    }

    /// Angular frequency × plant step of the stiffest contact mode, a rough
    /// bound: the contact law's slope at `load_n` (or the stick spring) on a
    /// lever of half a finger, against a nominal half's inertia.
    pub fn contact_step_ratio(&self, load_n: f64) -> f64 {
        let c = &self.contact;
        let n = c.normal_exponent;
        let slope = n * c.normal_stiffness.powf(1.0 / n) * load_n.powf((n - 1.0) / n);
        let lever = 0.5 * self.finger.length_mm;
        let k = slope.max(c.tangential_stiffness_n_per_mm) * lever * lever
            / self.finger.bending_stiffness_nmm_per_rad;
        let omega = std::f64::consts::TAU * self.finger.natural_hz;
        omega * (0.5 * k).sqrt() * f64::from(self.plant.step_us) * 1e-6
    }
}

/// SparkFun 4.5" flex sensor in a divider (sensor to the supply, resistor to ground).
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlexConfig {
    pub r_flat_kohm: f64,
    pub unit_spread: f64,
    pub k_per_rad: f64,
    pub r_divider_kohm: f64,
    pub relax_fraction: f64,
    pub relax_tau_s: f64,
    pub noise_mv: f64,
}

impl Default for FlexConfig {
    fn default() -> Self {
        FlexConfig {
            r_flat_kohm: 11.0,
            unit_spread: 0.3,
            k_per_rad: 3.7,
            r_divider_kohm: 47.0,
            relax_fraction: 0.04,
            relax_tau_s: 2.0,
            noise_mv: 3.0,
        }
    }
}

/// NXP MPXH6400A absolute pressure sensor.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PressureSensorConfig {
    pub sensitivity: f64,
    pub offset: f64,
    pub clip_low_v: f64,
    pub clip_high_v: f64,
    pub noise_fs: f64,
    pub offset_spread_fs: f64,
    pub full_span_v: f64,
}

impl Default for PressureSensorConfig {
    fn default() -> Self {
        PressureSensorConfig {
            sensitivity: 0.002421,
            offset: 0.00842,
            clip_low_v: 0.1,
            clip_high_v: 4.9,
            noise_fs: 0.005,
            offset_spread_fs: 0.015,
            full_span_v: 4.6,
        }
    }
}

/// OptiTrack motion capture of the markers.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MocapConfig {
    pub rate_hz: f64,
    pub noise_mm: f64,
    pub occlusion_rate_hz: f64,
    pub occlusion_mean_s: f64,
}

impl Default for MocapConfig {
    fn default() -> Self {
        MocapConfig {
            rate_hz: 120.0,
            noise_mm: 0.1,
            occlusion_rate_hz: 0.02,
            occlusion_mean_s: 0.2,
        }
    }
}

/// ATI Axia80 load cell under the bulb.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadCellConfig {
    pub noise_n: f64,
    pub noise_nm: f64,
    pub bias_drift_n_per_sqrt_s: f64,
    pub bias_drift_nm_per_sqrt_s: f64,
    pub range_n: [f64; 3],
    pub range_nm: [f64; 3],
    /// Power-up offset of Fx, Fy, Fz, N: what the untared sensor reads at no
    /// load. Only a tare (RDT bias 0x0042, Net F/T CAN bias 0x04) removes it.
    pub offset_n: [f64; 3],
    /// Power-up offset of Tx, Ty, Tz, N·m.
    pub offset_nm: [f64; 3],
}

impl Default for LoadCellConfig {
    fn default() -> Self {
        LoadCellConfig {
            noise_n: 0.05,
            noise_nm: 0.002,
            bias_drift_n_per_sqrt_s: 0.005,
            bias_drift_nm_per_sqrt_s: 0.0002,
            range_n: [500.0, 500.0, 900.0],
            range_nm: [20.0, 20.0, 20.0],
            // |F| = 5.0 N at rest, as an untared real rig reads (realism.md).
            offset_n: [1.2, -0.8, 4.79],
            offset_nm: [0.02, -0.015, 0.005],
        }
    }
}

/// Which sensor a saturation fault forces to its rail.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SaturatedSensor {
    #[default]
    Pressure,
    Flex,
    Monitor,
}

/// Faults injected on the PSoC link and its sensors. Times count from the
/// first START the device receives, so a test can place them reliably.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultConfig {
    pub corrupt_rate: f64,
    pub drop_rate: f64,
    pub stall_at_s: Option<f64>,
    pub stall_s: f64,
    pub disconnect_at_s: Option<f64>,
    pub reconnect_after_s: f64,
    pub saturate_at_s: Option<f64>,
    pub saturate_s: f64,
    pub saturate_channel: u8,
    pub saturate_sensor: SaturatedSensor,
}

impl Default for FaultConfig {
    fn default() -> Self {
        FaultConfig {
            corrupt_rate: 0.0,
            drop_rate: 0.0,
            stall_at_s: None,
            stall_s: 1.0,
            disconnect_at_s: None,
            reconnect_after_s: 1.0,
            saturate_at_s: None,
            saturate_s: 1.0,
            saturate_channel: 0,
            saturate_sensor: SaturatedSensor::Pressure,
        }
    }
}

impl SimConfig {
    /// Parse a TOML document; `origin` names it in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<SimConfig, ConfigError> {
        let cfg: SimConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Read and parse a TOML file.
    pub fn from_file(path: &Path) -> Result<SimConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        SimConfig::from_toml_str(&text, &path.display().to_string())
    }

    /// A config file (or the defaults), with `overrides` deep-merged on top:
    /// a JSON object of tables, e.g. `{"robot": "psf", "faults": {"drop_rate": 0.01}}`.
    /// A null value removes the key (back to its default).
    pub fn load(
        path: Option<&Path>,
        overrides: &serde_json::Value,
    ) -> Result<SimConfig, ConfigError> {
        let (text, origin) = match path {
            Some(p) => (
                std::fs::read_to_string(p).map_err(|source| ConfigError::Io {
                    path: p.display().to_string(),
                    source,
                })?,
                p.display().to_string(),
            ),
            None => (String::new(), "defaults".to_string()),
        };
        if overrides.as_object().is_none_or(|o| o.is_empty()) {
            return SimConfig::from_toml_str(&text, &origin);
        }
        let parse_err = |message: String| ConfigError::Parse {
            origin: origin.clone(),
            message,
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| parse_err(e.to_string()))?;
        merge(&mut table, overrides);
        let merged = toml::to_string(&table).map_err(|e| parse_err(e.to_string()))?;
        SimConfig::from_toml_str(&merged, &format!("{origin} + overrides"))
    }

    /// The defaults for one robot (`psg` or `psf`).
    pub fn for_robot(robot: Robot) -> SimConfig {
        SimConfig {
            robot,
            ..SimConfig::default()
        }
    }

    /// Channel count N: `board.n_channels`, or the robot's default.
    pub fn n_channels(&self) -> usize {
        match (self.board.n_channels, self.robot) {
            (Some(n), _) => usize::from(n),
            (None, Robot::Psg) => 3,
            (None, Robot::Psf) => 1,
        }
    }

    /// Check every value's range; the error names the first offending key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let b = &self.board;
        let n = self.n_channels();
        check(
            "board.n_channels",
            n as f64,
            (1..=6).contains(&n),
            "must be 1 to 6",
        )?;
        check(
            "board.adc_bits",
            b.adc_bits.into(),
            (8..=16).contains(&b.adc_bits),
            "must be 8 to 16",
        )?;
        check(
            "board.adc_vref_mv",
            b.adc_vref_mv.into(),
            b.adc_vref_mv > 0,
            "must be > 0",
        )?;
        check(
            "board.supply_divider_milli",
            b.supply_divider_milli.into(),
            b.supply_divider_milli >= 1000,
            "must be >= 1000 (a divider never amplifies)",
        )?;
        check(
            "board.pwm_high_mv",
            b.pwm_high_mv.into(),
            b.pwm_high_mv > 0,
            "must be > 0",
        )?;
        check(
            "board.max_rate_hz",
            b.max_rate_hz.into(),
            (1..=1000).contains(&b.max_rate_hz),
            "must be 1 to 1000 (one sample per plant step at most)",
        )?;
        check(
            "board.watchdog_ms",
            b.watchdog_ms.into(),
            b.watchdog_ms >= 10,
            "must be >= 10",
        )?;
        positive("board.overpressure_kpa", b.overpressure_kpa)?;
        non_negative("board.adc_noise_lsb", b.adc_noise_lsb)?;
        check(
            "board.supply_v",
            b.supply_v,
            b.supply_v > 0.0 && b.supply_v < 6.0,
            "must be in (0, 6) V",
        )?;
        non_negative("board.supply_ripple_mv", b.supply_ripple_mv)?;
        non_negative("board.supply_ripple_hz", b.supply_ripple_hz)?;
        check(
            "board.supply_max_v",
            b.supply_max_v,
            b.supply_max_v > b.supply_min_v,
            "must exceed board.supply_min_v",
        )?;
        let p = &self.plant;
        check(
            "plant.step_us",
            p.step_us.into(),
            (100..=10_000).contains(&p.step_us),
            "must be 100 to 10000 µs",
        )?;
        positive("plant.atmosphere_kpa", p.atmosphere_kpa)?;
        positive("plant.supply_kpa", p.supply_kpa)?;
        let r = &self.regulator;
        positive("regulator.tau_s", r.tau_s)?;
        check(
            "regulator.dead_time_s",
            r.dead_time_s,
            (0.0..=1.0).contains(&r.dead_time_s),
            "must be 0 to 1 s",
        )?;
        positive("regulator.full_scale_kpa", r.full_scale_kpa)?;
        positive("regulator.input_full_scale_v", r.input_full_scale_v)?;
        check(
            "regulator.min_kpa",
            r.min_kpa,
            r.min_kpa >= 0.0 && r.min_kpa < r.full_scale_kpa,
            "must be >= 0 and below regulator.full_scale_kpa",
        )?;
        non_negative("regulator.supply_margin_kpa", r.supply_margin_kpa)?;
        fraction("regulator.deadband_fs", r.deadband_fs)?;
        fraction("regulator.hysteresis_fs", r.hysteresis_fs)?;
        fraction("regulator.gain_error_fs", r.gain_error_fs)?;
        non_negative("regulator.monitor_noise_mv", r.monitor_noise_mv)?;
        let f = &self.finger;
        positive("finger.length_mm", f.length_mm)?;
        non_negative("finger.mount_radius_mm", f.mount_radius_mm)?;
        positive("finger.gain_rad_per_kpa", f.gain_rad_per_kpa)?;
        non_negative("finger.stiffening", f.stiffening)?;
        let nyquist = 0.1e6 / f64::from(p.step_us);
        check(
            "finger.natural_hz",
            f.natural_hz,
            f.natural_hz > 0.0 && f.natural_hz < nyquist,
            "must be > 0 and below a tenth of the plant step rate (stability)",
        )?;
        positive("finger.damping_ratio", f.damping_ratio)?;
        fraction("finger.creep_fraction", f.creep_fraction)?;
        positive("finger.creep_tau_s", f.creep_tau_s)?;
        check(
            "finger.spread",
            f.spread,
            (0.0..0.5).contains(&f.spread),
            "must be 0 to 0.5",
        )?;
        check(
            "finger.markers",
            f.markers as f64,
            (1..=32).contains(&f.markers),
            "must be 1 to 32",
        )?;
        positive(
            "finger.bending_stiffness_nmm_per_rad",
            f.bending_stiffness_nmm_per_rad,
        )?;
        let c = &self.contact;
        positive("contact.bulb_radius_mm", c.bulb_radius_mm)?;
        positive("contact.bulb_depth_mm", c.bulb_depth_mm)?;
        positive("contact.normal_stiffness", c.normal_stiffness)?;
        check(
            "contact.normal_exponent",
            c.normal_exponent,
            (1.0..=3.0).contains(&c.normal_exponent),
            "must be 1 to 3",
        )?;
        non_negative("contact.normal_damping_s_per_mm", c.normal_damping_s_per_mm)?;
        positive(
            "contact.tangential_stiffness_n_per_mm",
            c.tangential_stiffness_n_per_mm,
        )?;
        non_negative("contact.friction", c.friction)?;
        // The fingers sub-step a stiff contact (plant::rig); beyond that many sub-steps, refuse.
        let substeps = self.contact_substeps();
        check("contact.normal_stiffness", c.normal_stiffness, substeps <= MAX_CONTACT_SUBSTEPS, "is too stiff for plant.step_us (over 100 finger sub-steps per plant step): soften the contact or shorten the step")?;
        non_negative("contact.stem_mm", c.stem_mm)?;
        let w = &self.wear;
        positive("wear.exposure_ref_n", w.exposure_ref_n)?;
        non_negative("wear.slip_max_mm", w.slip_max_mm)?;
        positive("wear.slip_tau_s", w.slip_tau_s)?;
        check(
            "wear.softening_max",
            w.softening_max,
            (0.0..0.95).contains(&w.softening_max),
            "must be 0 to 0.95 (the pad keeps some stiffness)",
        )?;
        positive("wear.softening_tau_s", w.softening_tau_s)?;
        check(
            "wear.flex_drift_max",
            w.flex_drift_max,
            (-0.5..=1.0).contains(&w.flex_drift_max),
            "must be -0.5 to 1",
        )?;
        positive("wear.flex_drift_tau_s", w.flex_drift_tau_s)?;
        let h = &self.hysteresis;
        check(
            "hysteresis.friction_fraction",
            h.friction_fraction,
            (0.0..0.5).contains(&h.friction_fraction),
            "must be 0 to 0.5",
        )?;
        positive("hysteresis.switch_rad", h.switch_rad)?;
        let x = &self.flex;
        positive("flex.r_flat_kohm", x.r_flat_kohm)?;
        check(
            "flex.unit_spread",
            x.unit_spread,
            (0.0..0.9).contains(&x.unit_spread),
            "must be 0 to 0.9",
        )?;
        non_negative("flex.k_per_rad", x.k_per_rad)?;
        positive("flex.r_divider_kohm", x.r_divider_kohm)?;
        fraction("flex.relax_fraction", x.relax_fraction)?;
        positive("flex.relax_tau_s", x.relax_tau_s)?;
        non_negative("flex.noise_mv", x.noise_mv)?;
        let s = &self.pressure_sensor;
        positive("pressure_sensor.sensitivity", s.sensitivity)?;
        check(
            "pressure_sensor.clip_high_v",
            s.clip_high_v,
            s.clip_high_v > s.clip_low_v,
            "must exceed pressure_sensor.clip_low_v",
        )?;
        fraction("pressure_sensor.noise_fs", s.noise_fs)?;
        fraction("pressure_sensor.offset_spread_fs", s.offset_spread_fs)?;
        positive("pressure_sensor.full_span_v", s.full_span_v)?;
        let m = &self.mocap;
        check(
            "mocap.rate_hz",
            m.rate_hz,
            m.rate_hz > 0.0 && m.rate_hz <= 1e6 / f64::from(p.step_us),
            "must be > 0 and at most the plant step rate",
        )?;
        non_negative("mocap.noise_mm", m.noise_mm)?;
        non_negative("mocap.occlusion_rate_hz", m.occlusion_rate_hz)?;
        positive("mocap.occlusion_mean_s", m.occlusion_mean_s)?;
        let l = &self.load_cell;
        non_negative("load_cell.noise_n", l.noise_n)?;
        non_negative("load_cell.noise_nm", l.noise_nm)?;
        non_negative(
            "load_cell.bias_drift_n_per_sqrt_s",
            l.bias_drift_n_per_sqrt_s,
        )?;
        non_negative(
            "load_cell.bias_drift_nm_per_sqrt_s",
            l.bias_drift_nm_per_sqrt_s,
        )?;
        check(
            "load_cell.range_n",
            l.range_n[0],
            l.range_n.iter().all(|v| *v > 0.0),
            "every range must be > 0",
        )?;
        check(
            "load_cell.range_nm",
            l.range_nm[0],
            l.range_nm.iter().all(|v| *v > 0.0),
            "every range must be > 0",
        )?;
        for (key, offset) in [
            ("load_cell.offset_n", l.offset_n),
            ("load_cell.offset_nm", l.offset_nm),
        ] {
            let worst = offset.iter().copied().fold(0.0, |a: f64, v| {
                if v.is_finite() {
                    a.max(v.abs())
                } else {
                    f64::NAN
                }
            });
            check(key, worst, worst.is_finite(), "every offset must be finite")?;
        }
        let q = &self.faults;
        fraction("faults.corrupt_rate", q.corrupt_rate)?;
        fraction("faults.drop_rate", q.drop_rate)?;
        for (key, at) in [
            ("faults.stall_at_s", q.stall_at_s),
            ("faults.disconnect_at_s", q.disconnect_at_s),
            ("faults.saturate_at_s", q.saturate_at_s),
        ] {
            if let Some(t) = at {
                non_negative(key, t)?;
            }
        }
        non_negative("faults.stall_s", q.stall_s)?;
        non_negative("faults.reconnect_after_s", q.reconnect_after_s)?;
        non_negative("faults.saturate_s", q.saturate_s)?;
        check(
            "faults.saturate_channel",
            q.saturate_channel.into(),
            usize::from(q.saturate_channel) < n,
            "must be below the channel count",
        )?;
        Ok(())
    }
}

/// Deep-merge a JSON object into a TOML table (objects merge, other values replace, null removes).
fn merge(table: &mut toml::Table, overrides: &serde_json::Value) {
    let Some(obj) = overrides.as_object() else {
        return;
    };
    for (key, value) in obj {
        match value {
            serde_json::Value::Null => {
                table.remove(key);
            }
            serde_json::Value::Object(_) => {
                let entry = table
                    .entry(key.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                if let toml::Value::Table(inner) = entry {
                    merge(inner, value);
                } else {
                    *entry = json_to_toml(value);
                }
            }
            other => {
                table.insert(key.clone(), json_to_toml(other));
            }
        }
    }
}

fn json_to_toml(v: &serde_json::Value) -> toml::Value {
    use serde_json::Value as J;
    match v {
        J::Bool(b) => toml::Value::Boolean(*b),
        J::Number(n) => n
            .as_i64()
            .map(toml::Value::Integer)
            .unwrap_or_else(|| toml::Value::Float(n.as_f64().unwrap_or(f64::NAN))),
        J::String(s) => toml::Value::String(s.clone()),
        J::Array(a) => toml::Value::Array(a.iter().map(json_to_toml).collect()),
        J::Object(_) => {
            let mut t = toml::Table::new();
            merge(&mut t, v);
            toml::Value::Table(t)
        }
        J::Null => toml::Value::String(String::new()),
    }
}

fn check(key: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key,
            value: value.to_string(),
            reason,
        })
    }
}

fn positive(key: &'static str, v: f64) -> Result<(), ConfigError> {
    check(key, v, v > 0.0, "must be > 0")
}

fn non_negative(key: &'static str, v: f64) -> Result<(), ConfigError> {
    check(key, v, v >= 0.0, "must be >= 0")
}

fn fraction(key: &'static str, v: f64) -> Result<(), ConfigError> {
    check(key, v, (0.0..=1.0).contains(&v), "must be 0 to 1")
}
