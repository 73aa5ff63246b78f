//! The PSoC source's columns, and one SAMPLE converted into them.
use crate::protocol::{sample_flags, RawSample};
use crate::sensors::SensorModel;
use crate::source::{flags, Reading};

/// Column names of the PSoC source for `n` channels.
pub fn channel_names(n: usize) -> Vec<String> {
    let mut names = Vec::with_capacity(6 * n + 1);
    for prefix in ["pressure", "flex", "bend", "monitor", "duty", "cmd_duty"] {
        let unit = match prefix {
            "pressure" | "monitor" => "_kpa",
            "flex" => "_v",
            "bend" => "_deg",
            _ => "",
        };
        names.extend((0..n).map(|c| format!("{prefix}{c}{unit}")));
    }
    names.push("supply_v".into());
    names
}

/// Convert one SAMPLE into a reading in physical units, in the order of
/// [`channel_names`]; `commanded` holds the duties last sent, one per channel.
pub(super) fn to_reading(
    model: &SensorModel,
    commanded: &[f64],
    raw: &RawSample,
    host_ns: u64,
    device_us: Option<u64>,
) -> Reading {
    let physical = model.convert(raw);
    let n = commanded.len();
    let mut values = Vec::with_capacity(6 * n + 1);
    values.extend_from_slice(&physical.pressure_kpa[..n]);
    values.extend_from_slice(&physical.flex_v[..n]);
    values.extend_from_slice(&physical.bend_deg[..n]);
    values.extend_from_slice(&physical.monitor_kpa[..n]);
    values.extend_from_slice(&physical.duty[..n]);
    values.extend_from_slice(commanded);
    values.push(physical.supply_v);
    let mut bits = 0;
    if physical.saturated_mask() != 0 || raw.flags & sample_flags::OVERPRESSURE != 0 {
        bits |= flags::SATURATED;
    }
    if raw.flags & sample_flags::VENTED != 0 {
        bits |= flags::VENTED;
    }
    if raw.flags & sample_flags::WATCHDOG != 0 {
        bits |= flags::WATCHDOG | flags::FAULT;
    }
    if raw.flags & (sample_flags::ADC_FAULT | sample_flags::OVERPRESSURE) != 0 {
        bits |= flags::FAULT;
    }
    if values.iter().any(|v| v.is_nan()) {
        bits |= flags::MISSING;
    }
    Reading {
        host_ns,
        device_us,
        values,
        flags: bits,
    }
}
