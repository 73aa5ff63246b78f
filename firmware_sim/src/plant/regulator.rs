//! SMC ITV1030 electro-pneumatic regulator (docs/hardware.md §1): first order plus
//! dead time, command clipped to the set range and the supply, deadband,
//! backlash and a per-unit gain error; 1–5 V monitor output.
use std::collections::VecDeque;

use crate::config::RegulatorConfig;

pub struct Regulator {
    cfg: RegulatorConfig,
    /// Highest output the supply allows, kPa gauge.
    max_kpa: f64,
    /// This unit's gain (1 ± gain error).
    gain: f64,
    /// Set points waiting out the dead time, one per plant step.
    delay: VecDeque<f64>,
    /// Set point after the backlash (play) element, kPa.
    played: f64,
    /// Output pressure, kPa gauge.
    p_kpa: f64,
}

impl Regulator {
    pub fn new(cfg: &RegulatorConfig, supply_kpa: f64, gain: f64, step_s: f64) -> Regulator {
        let delay_steps = (cfg.dead_time_s / step_s).round() as usize;
        Regulator {
            cfg: cfg.clone(),
            max_kpa: cfg
                .full_scale_kpa
                .min(supply_kpa - cfg.supply_margin_kpa)
                .max(0.0),
            gain,
            delay: std::iter::repeat_n(0.0, delay_steps.max(1)).collect(),
            played: 0.0,
            p_kpa: 0.0,
        }
    }

    /// The set point that an input voltage requests, kPa gauge, after the
    /// clip to the set range. Below the minimum set pressure the ITV exhausts
    /// (0 V input vents the finger).
    pub fn set_point_kpa(&self, input_v: f64) -> f64 {
        let requested = self.gain * self.cfg.full_scale_kpa * input_v / self.cfg.input_full_scale_v;
        if requested < self.cfg.min_kpa {
            0.0
        } else {
            requested.min(self.max_kpa)
        }
    }

    /// Advance one plant step of `dt` seconds with the command voltage `input_v`.
    pub fn step(&mut self, input_v: f64, dt: f64) {
        self.delay.push_back(self.set_point_kpa(input_v));
        let delayed = self.delay.pop_front().unwrap_or(0.0);
        // Backlash: the set point moves only once the command leaves the play band.
        let half_play = 0.5 * self.cfg.hysteresis_fs * self.cfg.full_scale_kpa;
        if delayed == 0.0 {
            self.played = 0.0; // exhaust is a valve state, not a set point: no play
        } else if delayed > self.played + half_play {
            self.played = delayed - half_play;
        } else if delayed < self.played - half_play {
            self.played = delayed + half_play;
        }
        // Deadband: the valve does not correct errors below its sensitivity.
        let error = self.played - self.p_kpa;
        let deadband = self.cfg.deadband_fs * self.cfg.full_scale_kpa;
        if error.abs() > deadband || self.played == 0.0 {
            // Exact discretisation of dP/dt = (P_cmd - P)/tau, stable for any step.
            self.p_kpa += error * (1.0 - (-dt / self.cfg.tau_s).exp());
        }
        self.p_kpa = self.p_kpa.max(0.0);
    }

    /// Output pressure, kPa gauge.
    pub fn pressure_kpa(&self) -> f64 {
        self.p_kpa
    }

    /// Monitor output, volts: 1 + 4·P/F.S.
    pub fn monitor_v(&self) -> f64 {
        1.0 + 4.0 * self.p_kpa / self.cfg.full_scale_kpa
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn regulator() -> Regulator {
        Regulator::new(&RegulatorConfig::default(), 600.0, 1.0, 0.001)
    }

    #[test]
    fn set_point_scales_and_clips() {
        let r = regulator();
        assert!((r.set_point_kpa(5.0) - 250.0).abs() < 1e-9);
        assert_eq!(r.set_point_kpa(0.0), 0.0);
        assert_eq!(r.set_point_kpa(0.05), 0.0); // 2.5 kPa < 5 kPa minimum: exhaust
        assert_eq!(r.set_point_kpa(20.0), 500.0);
        let weak_supply = Regulator::new(&RegulatorConfig::default(), 300.0, 1.0, 0.001);
        assert_eq!(weak_supply.set_point_kpa(10.0), 200.0);
    }

    #[test]
    fn first_order_with_dead_time() {
        let mut r = regulator();
        for _ in 0..29 {
            r.step(5.0, 0.001);
        }
        assert_eq!(r.pressure_kpa(), 0.0, "nothing moves during the dead time");
        for _ in 0..200 {
            r.step(5.0, 0.001);
        }
        // One tau after the dead time: 63 % of the step (less the backlash).
        let p = r.pressure_kpa();
        assert!((150.0..165.0).contains(&p), "p = {p}");
        for _ in 0..3000 {
            r.step(5.0, 0.001);
        }
        assert!((r.pressure_kpa() - 248.75).abs() < 1.5);
        assert!((r.monitor_v() - (1.0 + 4.0 * r.pressure_kpa() / 500.0)).abs() < 1e-12);
    }
}
