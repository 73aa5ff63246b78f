//! The HAL implemented on the plant model: the ADC converts the rig's analog
//! signals (with ADC noise and quantisation), the PWM drives the regulators'
//! command voltage, the USB endpoint is a pair of byte queues and the timer is
//! plant time.
use std::collections::VecDeque;

use rand_chacha::ChaCha8Rng;

use super::hal::{AdcInput, Hal};
use crate::plant::rng::{gauss, stream, Stream};
use crate::plant::{Analog, Rig};

/// Bytes the emulated USB IN endpoint buffers before refusing frames (the
/// PSoC's CDC buffer plus the host's unread data).
const TX_CAPACITY: usize = 64 * 1024;

pub struct EmulatedHal {
    pub rig: Rig,
    adc_rng: ChaCha8Rng,
    adc_full_scale: f64,
    vref_v: f64,
    supply_divider: f64,
    pwm_high_v: f64,
    adc_noise_lsb: f64,
    /// Host → device bytes not yet read by the firmware.
    pub rx: VecDeque<u8>,
    /// Device → host bytes not yet taken by the link.
    pub tx: Vec<u8>,
    /// An input forced to its rail (sensor saturation fault).
    pub saturated: Option<AdcInput>,
}

impl EmulatedHal {
    pub fn new(rig: Rig, seed: u64) -> EmulatedHal {
        let b = &rig.config().board;
        EmulatedHal {
            adc_rng: stream(seed, Stream::Adc),
            adc_full_scale: f64::from((1u32 << b.adc_bits) - 1),
            vref_v: f64::from(b.adc_vref_mv) / 1000.0,
            supply_divider: f64::from(b.supply_divider_milli) / 1000.0,
            pwm_high_v: f64::from(b.pwm_high_mv) / 1000.0,
            adc_noise_lsb: b.adc_noise_lsb,
            rig,
            rx: VecDeque::new(),
            tx: Vec::new(),
            saturated: None,
        }
    }

    fn analog(input: AdcInput) -> Analog {
        match input {
            AdcInput::Supply => Analog::Supply,
            AdcInput::Pressure(i) => Analog::Pressure(i.into()),
            AdcInput::Flex(i) => Analog::Flex(i.into()),
            AdcInput::Monitor(i) => Analog::Monitor(i.into()),
        }
    }
}

impl Hal for EmulatedHal {
    fn micros(&self) -> u32 {
        self.rig.t_us() as u32
    }

    fn adc_read(&mut self, input: AdcInput) -> u16 {
        let analog = Self::analog(input);
        let mut volts = if self.saturated == Some(input) {
            self.rig.rail_volts(analog)
        } else {
            self.rig.analog_volts(analog, &mut self.adc_rng)
        };
        if input == AdcInput::Supply {
            volts /= self.supply_divider;
        }
        let counts = volts / self.vref_v * self.adc_full_scale
            + gauss(&mut self.adc_rng, self.adc_noise_lsb);
        counts.round().clamp(0.0, self.adc_full_scale) as u16
    }

    fn pwm_write(&mut self, ch: u8, duty: u16) {
        self.rig
            .set_command_v(ch.into(), f64::from(duty) / 65535.0 * self.pwm_high_v);
    }

    fn usb_read(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.rx.len());
        for (slot, byte) in buf.iter_mut().zip(self.rx.drain(..n)) {
            *slot = byte;
        }
        n
    }

    fn usb_write(&mut self, bytes: &[u8]) -> bool {
        if self.tx.len() + bytes.len() > TX_CAPACITY {
            return false;
        }
        self.tx.extend_from_slice(bytes);
        true
    }
}
