//! The ATI Net F/T CAN layout (manual 9620-05-Net FT, §15; docs/hardware.md §4).
//! Pure codec: the frames come from python-can (socketcand) or any CAN link.
//!
//! Little-endian two's complement. The host sends a 1-byte request on the base
//! ID; the "short" answer is two 8-byte frames of four i16 each:
//!
//! ```text
//! request  base+0: [0x02]            short data request   ([0x04] = bias)
//! answer   base+5: Fx  Tx  Fy  Ty    (i16 LE, counts)
//!          base+6: Fz  Tz  status  sample#
//! ```
//!
//! The 16-bit counts are scaled by counts-per-force / -torque of the box's
//! CAN calibration (configurable; a new request aborts the one in progress).

use crate::sequence::SequenceCounter;

/// Request byte for one "short" (16-bit) sample.
pub const REQUEST_SHORT: u8 = 0x02;
/// Request byte for a software bias.
pub const REQUEST_BIAS: u8 = 0x04;
/// Offset of the answer frame with Fx, Tx, Fy, Ty from the base ID.
pub const FRAME_A_OFFSET: u32 = 5;
/// Offset of the answer frame with Fz, Tz, status, sample# from the base ID.
pub const FRAME_B_OFFSET: u32 = 6;

/// Status bit the emulator sets when the sensing range is exceeded (the upper
/// half of the RDT status word, whose bit 30 is the overload).
pub const STATUS_RANGE_EXCEEDED: u16 = 0x4000;

/// Why a CAN frame was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum NetFtCanError {
    /// An answer frame without exactly 8 data bytes.
    #[error("Net F/T frame {id:#x} has {len} data bytes (expected 8)")]
    Length { id: u32, len: usize },
    /// A base+6 frame without the base+5 frame before it (lost or reordered).
    #[error("Net F/T frame {id:#x} arrived without its first half")]
    Unpaired { id: u32 },
}

/// One decoded short sample, in counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct NetFtSample {
    /// Fx, Fy, Fz, Tx, Ty, Tz (counts; wire order differs, see the module doc).
    pub counts: [i16; 6],
    /// The box's status word (non-zero = an error or a range exceeded).
    pub status: u16,
    /// The box's 16-bit sample counter.
    pub sample: u16,
}

/// Counts-per-unit of the 16-bit CAN values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NetFtScale {
    /// Counts per newton.
    pub counts_per_force: f64,
    /// Counts per newton-metre.
    pub counts_per_torque: f64,
}

impl Default for NetFtScale {
    /// 32 counts/N and 1000 counts/N·m: the Axia80-M20 ranges (900 N, 20 N·m)
    /// fit in an i16 with headroom.
    fn default() -> Self {
        NetFtScale {
            counts_per_force: 32.0,
            counts_per_torque: 1000.0,
        }
    }
}

impl NetFtScale {
    /// `[Fx, Fy, Fz, Tx, Ty, Tz]` in N and N·m.
    pub fn to_wrench(&self, counts: &[i16; 6]) -> [f64; 6] {
        super::counts_to_wrench(counts, self.counts_per_force, self.counts_per_torque)
    }

    /// Counts of a wrench, rounded and saturated to i16 (NaN gives 0).
    pub fn to_counts(&self, force_n: &[f64; 3], torque_nm: &[f64; 3]) -> [i16; 6] {
        super::wrench_to_counts(
            force_n,
            torque_nm,
            self.counts_per_force,
            self.counts_per_torque,
        )
        .map(|c| c as i16)
    }
}

fn i16_at(data: &[u8], k: usize) -> i16 {
    i16::from_le_bytes([data[2 * k], data[2 * k + 1]])
}

/// The two answer frames (ID offset, 8 data bytes each) of one sample.
pub fn encode_short(sample: &NetFtSample) -> [(u32, [u8; 8]); 2] {
    let [fx, fy, fz, tx, ty, tz] = sample.counts;
    let pack = |w: [i16; 4]| {
        let mut b = [0u8; 8];
        for (k, v) in w.iter().enumerate() {
            b[2 * k..2 * k + 2].copy_from_slice(&v.to_le_bytes());
        }
        b
    };
    [
        (FRAME_A_OFFSET, pack([fx, tx, fy, ty])),
        (
            FRAME_B_OFFSET,
            pack([fz, tz, sample.status as i16, sample.sample as i16]),
        ),
    ]
}

/// Pairs answer frames into samples and counts what it had to reject.
#[derive(Clone, Debug)]
pub struct NetFtAssembler {
    base_id: u32,
    first_half: Option<[i16; 4]>,
    sequence: SequenceCounter,
    /// Frames rejected (wrong length, second half without first).
    pub malformed: u64,
    /// Samples missing according to the sample counter (not duplicates or late ones).
    pub gaps: u64,
    /// Samples whose sample# had already arrived (not yielded).
    pub duplicates: u64,
    /// Samples that arrived after a higher sample# (stale, not yielded).
    pub reordered: u64,
}

impl NetFtAssembler {
    /// An assembler for the box at `base_id` (its DIP switches).
    pub fn new(base_id: u32) -> Self {
        NetFtAssembler {
            base_id,
            first_half: None,
            sequence: SequenceCounter::new(16),
            malformed: 0,
            gaps: 0,
            duplicates: 0,
            reordered: 0,
        }
    }

    /// The box's base ID.
    pub fn base_id(&self) -> u32 {
        self.base_id
    }

    /// The 1-byte request frame data for one short sample, sent on the base ID.
    pub fn request(&self) -> (u32, [u8; 1]) {
        (self.base_id, [REQUEST_SHORT])
    }

    /// The bias request, sent on the base ID.
    pub fn bias_request(&self) -> (u32, [u8; 1]) {
        (self.base_id, [REQUEST_BIAS])
    }

    /// Feed one received frame. Frames of other IDs are ignored (`Ok(None)`);
    /// the second answer frame completes a sample, unless its sample# is a
    /// duplicate or late (counted, `Ok(None)`). A bad frame is counted in
    /// `malformed` and returned as the error, and never yields a sample.
    pub fn feed(&mut self, id: u32, data: &[u8]) -> Result<Option<NetFtSample>, NetFtCanError> {
        let offset = id.wrapping_sub(self.base_id);
        if offset != FRAME_A_OFFSET && offset != FRAME_B_OFFSET {
            return Ok(None);
        }
        if data.len() != 8 {
            self.malformed += 1;
            self.first_half = None;
            return Err(NetFtCanError::Length {
                id,
                len: data.len(),
            });
        }
        let words = [
            i16_at(data, 0),
            i16_at(data, 1),
            i16_at(data, 2),
            i16_at(data, 3),
        ];
        if offset == FRAME_A_OFFSET {
            self.first_half = Some(words);
            return Ok(None);
        }
        let Some([fx, tx, fy, ty]) = self.first_half.take() else {
            self.malformed += 1;
            return Err(NetFtCanError::Unpaired { id });
        };
        let [fz, tz, status, sample] = words;
        let sample = sample as u16;
        let order = self.sequence.observe(u64::from(sample));
        let counted = self.sequence.stats();
        (self.gaps, self.duplicates, self.reordered) =
            (counted.missing, counted.duplicates, counted.reordered);
        if !order.is_newest() {
            return Ok(None); // a repeated or late answer: not newer than the last one
        }
        Ok(Some(NetFtSample {
            counts: [fx, fy, fz, tx, ty, tz],
            status: status as u16,
            sample,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_pair_into_a_sample_in_axis_order() {
        let s = NetFtSample {
            counts: [1, -2, 3, -4, 5, -6],
            status: 0,
            sample: 7,
        };
        let [(ida, a), (idb, b)] = encode_short(&s);
        let mut asm = NetFtAssembler::new(0x100);
        assert_eq!(asm.feed(0x100 + ida, &a), Ok(None));
        assert_eq!(asm.feed(0x100 + idb, &b), Ok(Some(s)));
        assert_eq!(
            asm.feed(0x123, &[1, 2]),
            Ok(None),
            "foreign IDs are ignored"
        );
    }

    #[test]
    fn bad_frames_are_counted_and_never_yield() {
        let mut asm = NetFtAssembler::new(0x100);
        assert!(matches!(
            asm.feed(0x106, &[0; 8]),
            Err(NetFtCanError::Unpaired { .. })
        ));
        assert!(matches!(
            asm.feed(0x105, &[0; 7]),
            Err(NetFtCanError::Length { len: 7, .. })
        ));
        assert!(matches!(
            asm.feed(0x106, &[0; 8]),
            Err(NetFtCanError::Unpaired { .. })
        ));
        assert_eq!(asm.malformed, 3);
    }
}
