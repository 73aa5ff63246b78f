//! What every load-cell source shares, whichever wire it comes over (RDT/UDP
//! in `sources::rdt_source`, the Net F/T CAN layout read through python-can):
//! its sampler channels and how its status word becomes reading flags.
use crate::source::flags;

/// The load cell's channels (sampler columns `loadcell.fx_n` ...): forces in N,
/// torques in N·m, in the sensor's axis order.
pub const CHANNELS: [&str; 6] = ["fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm"];

/// Source-specific reading flag: the status word has bits set other than the
/// range-exceeded bit (the sensor reports an error).
pub const FLAG_STATUS_ERROR: u32 = 1 << 16;

/// The reading flags of a status word whose range-exceeded bit is `range_bit`
/// (RDT: bit 30; Net F/T CAN: 0x4000): that bit means the value is saturated
/// (kept, flagged); any other bit is a sensor error, a fault.
pub fn status_flags(status: u32, range_bit: u32) -> u32 {
    let mut bits = 0;
    if status & range_bit != 0 {
        bits |= flags::SATURATED;
    }
    if status & !range_bit != 0 {
        bits |= flags::FAULT | FLAG_STATUS_ERROR;
    }
    bits
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_range_bit_saturates_and_any_other_bit_is_a_fault() {
        assert_eq!(status_flags(0, 0x4000), 0);
        assert_eq!(status_flags(0x4000, 0x4000), flags::SATURATED);
        assert_eq!(
            status_flags(0x0001, 0x4000),
            flags::FAULT | FLAG_STATUS_ERROR
        );
        assert_eq!(
            status_flags(0x4001, 0x4000),
            flags::SATURATED | flags::FAULT | FLAG_STATUS_ERROR
        );
    }
}
