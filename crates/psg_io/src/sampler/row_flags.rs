//! Bits of a row's `flags`, and how a source reading's bits map onto them.
use crate::source::flags;

/// Some source's value is older than `stale_after`.
pub const STALE: u32 = 1 << 0;
/// Some source has no value yet (its columns are NaN).
pub const MISSING: u32 = 1 << 1;
/// A sensor reads at or beyond its range.
pub const SATURATED: u32 = 1 << 2;
/// The device has its valves vented.
pub const VENTED: u32 = 1 << 3;
/// A device fault was reported with or before this row.
pub const FAULT: u32 = 1 << 4;
/// The device watchdog tripped.
pub const WATCHDOG: u32 = 1 << 5;
/// Some value in the row is NaN (occluded marker, missing channel).
pub const PARTIAL: u32 = 1 << 6;
/// A source is disconnected.
pub const DISCONNECTED: u32 = 1 << 7;
/// One or more ticks right before this row were skipped (overrun).
pub const AFTER_OVERRUN: u32 = 1 << 8;
/// Bit `STALE_SOURCE_BASE + i`: source `i` (in `sources` order) is stale
/// or missing. Sources beyond 16 share bit 31.
pub const STALE_SOURCE_BASE: u32 = 16;

/// Source reading bits → row bits.
pub(super) fn map_reading_flags(bits: u32) -> u32 {
    let mut row = 0;
    if bits & flags::SATURATED != 0 {
        row |= SATURATED;
    }
    if bits & flags::VENTED != 0 {
        row |= VENTED;
    }
    if bits & flags::FAULT != 0 {
        row |= FAULT;
    }
    if bits & flags::WATCHDOG != 0 {
        row |= WATCHDOG;
    }
    if bits & flags::MISSING != 0 {
        row |= PARTIAL;
    }
    row
}

/// Every row flag by name, for the bindings (`psg._psg_io.ROW_FLAGS`): masks,
/// except `STALE_SOURCE_BASE`, which is the bit index of source 0's stale bit.
pub const ALL: [(&str, u32); 10] = [
    ("STALE", STALE),
    ("MISSING", MISSING),
    ("SATURATED", SATURATED),
    ("VENTED", VENTED),
    ("FAULT", FAULT),
    ("WATCHDOG", WATCHDOG),
    ("PARTIAL", PARTIAL),
    ("DISCONNECTED", DISCONNECTED),
    ("AFTER_OVERRUN", AFTER_OVERRUN),
    ("STALE_SOURCE_BASE", STALE_SOURCE_BASE),
];
