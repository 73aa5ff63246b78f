//! Extends the wrapping u32 counters devices send (PSoC `t_us`, RDT
//! `ft_sequence`) to 64 bits.

/// Extends a wrapping u32 device counter to 64 bits.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Unwrap32 {
    last: Option<u32>,
    high: u64,
}

impl Unwrap32 {
    pub(crate) fn extend(&mut self, v: u32) -> u64 {
        if let Some(last) = self.last {
            // A jump back by more than half the range is a wrap.
            if v < last && last - v > u32::MAX / 2 {
                self.high += 1 << 32;
            }
        }
        self.last = Some(v);
        self.high | u64::from(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unwrap_extends_past_2_pow_32() {
        let mut u = Unwrap32::default();
        assert_eq!(u.extend(u32::MAX), u64::from(u32::MAX));
        assert_eq!(u.extend(3), (1 << 32) + 3);
    }

    #[test]
    fn a_small_step_back_is_not_a_wrap() {
        let mut u = Unwrap32::default();
        assert_eq!(u.extend(1000), 1000);
        assert_eq!(u.extend(990), 990);
    }
}
