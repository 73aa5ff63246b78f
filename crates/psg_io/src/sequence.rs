//! Sequence accounting shared by every decoder: PSoC `seq` (u16), RDT
//! `rdt_sequence` (u32), NatNet frame number (u32), Net F/T CAN sample# (u16).
//!
//! The rule (docs/protocol.md, "Sequence numbers"): a receiver keeps the
//! highest number it accepted (`last`, in the modular sense) and a bitmap of
//! which of the [`WINDOW`] numbers below it arrived. For the next number `seq`,
//! with `d = (seq − last) mod 2^bits`:
//!
//! - `d == 0`, or `seq` behind `last` by less than [`WINDOW`] with its bit
//!   already set: a **duplicate**. Nothing else changes.
//! - `1 ≤ d < 2^(bits−1)`: **forward**. `d > 1` is a *gap* that adds `d − 1`
//!   to *missing*; `seq` becomes `last`.
//! - behind `last` by less than [`WINDOW`], bit clear: **reordered** (late).
//!   It was counted missing when `last` jumped over it, so *missing* drops by
//!   one: only numbers that never arrived stay missing.
//! - further behind: either a very late frame or a sender that restarted its
//!   count. It is held; if the next number is the held one + 1, the sender
//!   **restarted** (the count resumes from it, nothing is missing); otherwise
//!   the held frame was late and counts as reordered (its missing count cannot
//!   be corrected: it is outside the window).
//!
//! A 65,535 → 0 wrap is an ordinary step forward.

/// How many numbers below the highest one are remembered (bits of the bitmap).
pub const WINDOW: u64 = 64;

/// Counters of one sequence, monotonically increasing except `missing`,
/// which a late frame corrects downwards.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct SequenceStats {
    /// Forward jumps of more than one (a reordered pair makes one too).
    pub gaps: u64,
    /// Numbers skipped and not (yet) arrived late: the frames really lost.
    pub missing: u64,
    /// Frames whose number had already arrived.
    pub duplicates: u64,
    /// Frames that arrived after a higher number.
    pub reordered: u64,
    /// Times the sender restarted its count (a reset device).
    pub restarts: u64,
}

/// How one number relates to the ones before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeqOrder {
    /// The first number seen (after creation or [`SequenceCounter::reset`]).
    First,
    /// The next number, or a jump forward over `missing` numbers (0 = in order).
    Forward { missing: u64 },
    /// A number that had already arrived.
    Duplicate,
    /// A late number, older than the newest: its data are stale.
    Reordered,
    /// Far behind the newest: held until the next number tells a late frame
    /// from a restart. Its data are not the newest.
    Held,
    /// The sender restarted: this number continues the held one.
    Restarted,
}

impl SeqOrder {
    /// True when the frame carries the newest data (keep it as the latest reading).
    pub fn is_newest(self) -> bool {
        matches!(
            self,
            SeqOrder::First | SeqOrder::Forward { .. } | SeqOrder::Restarted
        )
    }
}

/// Applies the rule above to one stream of `bits`-wide sequence numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SequenceCounter {
    modulus_mask: u64,
    half: u64,
    last: Option<u64>,
    /// Bit k set: `last − k` arrived (bit 0 is `last` itself).
    seen: u64,
    held: Option<u64>,
    stats: SequenceStats,
}

impl SequenceCounter {
    /// A counter for `bits`-wide numbers (1 ..= 63; 16 for the PSoC, 32 for RDT).
    pub fn new(bits: u32) -> Self {
        assert!((1..=63).contains(&bits), "sequence width {bits} bits");
        SequenceCounter {
            modulus_mask: (1u64 << bits) - 1,
            half: 1u64 << (bits - 1),
            last: None,
            seen: 0,
            held: None,
            stats: SequenceStats::default(),
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> SequenceStats {
        self.stats
    }

    /// Forget the history (the sender restarts its count on a new request, a
    /// reconnect); the counters are kept.
    pub fn reset(&mut self) {
        self.last = None;
        self.seen = 0;
        self.held = None;
    }

    /// Take in the next number (only its low `bits` are used) and classify it.
    pub fn observe(&mut self, seq: u64) -> SeqOrder {
        let seq = seq & self.modulus_mask;
        let Some(last) = self.last else {
            self.last = Some(seq);
            self.seen = 1;
            return SeqOrder::First;
        };
        let d = seq.wrapping_sub(last) & self.modulus_mask;
        if d == 0 {
            self.stats.duplicates += 1;
            return SeqOrder::Duplicate;
        }
        if d < self.half {
            self.settle_held_as_late();
            self.seen = if d >= WINDOW { 0 } else { self.seen << d } | 1;
            self.last = Some(seq);
            let missing = d - 1;
            if missing > 0 {
                self.stats.gaps += 1;
                self.stats.missing += missing;
            }
            return SeqOrder::Forward { missing };
        }
        let behind = (self.modulus_mask + 1) - d;
        if behind < WINDOW {
            self.settle_held_as_late();
            let bit = 1u64 << behind;
            if self.seen & bit != 0 {
                self.stats.duplicates += 1;
                return SeqOrder::Duplicate;
            }
            self.seen |= bit;
            self.stats.reordered += 1;
            self.stats.missing = self.stats.missing.saturating_sub(1);
            return SeqOrder::Reordered;
        }
        match self.held.take() {
            Some(h) if seq == (h + 1) & self.modulus_mask => {
                self.stats.restarts += 1;
                self.last = Some(seq);
                self.seen = 0b11;
                SeqOrder::Restarted
            }
            Some(h) if seq == h => {
                self.held = Some(h);
                self.stats.duplicates += 1;
                SeqOrder::Duplicate
            }
            previous => {
                if previous.is_some() {
                    self.stats.reordered += 1;
                }
                self.held = Some(seq);
                SeqOrder::Held
            }
        }
    }

    /// A held far-behind frame followed by a normal one was a late frame.
    fn settle_held_as_late(&mut self) {
        if self.held.take().is_some() {
            self.stats.reordered += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(bits: u32, seqs: &[u64]) -> (Vec<SeqOrder>, SequenceStats) {
        let mut c = SequenceCounter::new(bits);
        let orders = seqs.iter().map(|&s| c.observe(s)).collect();
        (orders, c.stats())
    }

    #[test]
    fn a_duplicate_is_not_65535_missing_frames() {
        let (orders, s) = run(16, &[10, 11, 11, 12]);
        assert_eq!(orders[2], SeqOrder::Duplicate);
        assert_eq!((s.duplicates, s.missing, s.gaps, s.reordered), (1, 0, 0, 0));
    }

    #[test]
    fn a_swapped_pair_is_reordered_not_lost() {
        let (orders, s) = run(16, &[1, 3, 2, 4]);
        assert_eq!(orders[2], SeqOrder::Reordered);
        assert!(!orders[2].is_newest());
        assert_eq!((s.reordered, s.missing, s.duplicates), (1, 0, 0));
        // The late frame again is a duplicate, and does not correct twice.
        let (_, s) = run(16, &[1, 3, 2, 2, 5]);
        assert_eq!((s.reordered, s.duplicates, s.missing), (1, 1, 1));
    }

    #[test]
    fn real_gaps_count_as_missing_across_the_wrap() {
        let (_, s) = run(16, &[65534, 65535, 0, 3]);
        assert_eq!((s.gaps, s.missing), (1, 2));
        let (_, s) = run(32, &[u64::from(u32::MAX) - 1, u64::from(u32::MAX), 2]);
        assert_eq!((s.gaps, s.missing), (1, 2));
    }

    #[test]
    fn a_restart_is_not_a_gap_and_a_very_late_frame_is_reordered() {
        let (orders, s) = run(16, &[5000, 5001, 0, 1, 2]);
        assert_eq!(orders[2], SeqOrder::Held);
        assert_eq!(orders[3], SeqOrder::Restarted);
        assert_eq!((s.restarts, s.missing, s.reordered), (1, 0, 0));
        let (_, s) = run(16, &[5000, 5001, 100, 5002]);
        assert_eq!((s.restarts, s.missing, s.reordered), (0, 0, 1));
    }

    #[test]
    fn reset_forgets_the_previous_number() {
        let mut c = SequenceCounter::new(32);
        c.observe(40);
        c.reset();
        assert_eq!(c.observe(1), SeqOrder::First);
        assert_eq!(c.stats(), SequenceStats::default());
    }
}
