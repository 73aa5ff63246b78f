//! The hardware abstraction the firmware runs on: exactly what the PSoC 5LP
//! board offers it (SAR ADC inputs, PWM outputs, USB CDC endpoint, a µs timer).
//! The real board implements it over the Cypress PSoC Creator components; the
//! emulator implements it over the plant model ([`super::emulated_hal`]).

/// The analog inputs wired to the ADC's multiplexer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdcInput {
    /// The sensor supply, through the board's supply divider.
    Supply,
    /// MPXH6400A output of channel i.
    Pressure(u8),
    /// Flex-sensor divider output of channel i.
    Flex(u8),
    /// ITV1030 monitor output of channel i.
    Monitor(u8),
}

pub trait Hal {
    /// Free-running microsecond timer (wraps at 2^32, as a 32-bit hardware counter does).
    fn micros(&self) -> u32;
    /// One ADC conversion of `input`, in counts (0 ..= 2^adc_bits − 1).
    fn adc_read(&mut self, input: AdcInput) -> u16;
    /// Set the PWM compare value of channel `ch` (0 = 0 %, 65535 = 100 % of the period).
    fn pwm_write(&mut self, ch: u8, duty: u16);
    /// Move up to `buf.len()` received USB bytes into `buf`; returns how many (0 = none).
    fn usb_read(&mut self, buf: &mut [u8]) -> usize;
    /// Queue bytes on the USB IN endpoint; returns false (and sends nothing) when
    /// the endpoint buffer has no room for all of them, as a full CDC buffer does.
    fn usb_write(&mut self, bytes: &[u8]) -> bool;
}
