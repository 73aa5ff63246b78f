//! A source fed from outside the sampler thread: a reader running elsewhere
//! (a Python thread on python-can, a test) pushes each new reading into a
//! shared slot; the sampler takes the newest one at its tick like any other
//! [`Source`]'s.
//!
//! ```text
//! let feed = ExternalFeed::new("loadcell", &["fx_n", "fy_n", "fz_n"], MonotonicClock::new())?;
//! let sampler = Sampler::with_parts(link, vec![Box::new(feed.source())], clock, config)?;
//! // reader thread:
//! feed.push(&[1.0, 2.0, 3.0], 0)?;    // stamped now on the feed's clock
//! feed.count(ExternalCounts { gaps: 1, ..Default::default() });  // an answer that never came
//! feed.disconnected();                 // the reader lost its bus; polls fail until the next push
//! ```
//!
//! A push is stamped with the feed's clock when it arrives, so the age the
//! sampler reports is the reading's own, not the time to the next tick. Give
//! the feed the sampler's clock (both `MonotonicClock`s read the same
//! CLOCK_MONOTONIC). A reader that stops pushing is seen as a growing age:
//! the sampler flags the value stale and the row never carries it forward
//! as fresh. A dropped or closed feed polls as `Disconnected`.
use std::sync::{Arc, Mutex, MutexGuard};

use crate::clock::Clock;
use crate::source::{flags, Reading, Source, SourceError, SourceStats};

/// Why a push was refused (nothing was stored).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ExternalFeedError {
    /// The feed was built with other channels.
    #[error("feed {name:?} has {expected} channels, the push has {got} values")]
    WrongLength {
        name: String,
        expected: usize,
        got: usize,
    },
    /// Only finite values or NaN (missing) are readings.
    #[error("feed {name:?}: value {index} = {value} is infinite (use NaN for a missing value)")]
    Infinite {
        name: String,
        index: usize,
        value: f64,
    },
    /// `close()` was called.
    #[error("feed {name:?} is closed")]
    Closed { name: String },
    /// The name or channels cannot make sampler columns.
    #[error("bad feed: {0}")]
    Config(String),
}

/// Counters a reader adds to the feed's [`SourceStats`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExternalCounts {
    /// Frames/packets the reader rejected.
    pub malformed: u64,
    /// Readings known lost (a sequence gap, a request never answered).
    pub gaps: u64,
    /// Frames rejected by their checksum.
    pub crc_errors: u64,
    /// Readings whose sequence number had already arrived.
    pub duplicates: u64,
    /// Readings that arrived after a higher sequence number.
    pub reordered: u64,
}

/// What the reader left in the slot.
struct Slot {
    /// The newest reading and its push number (0 = none yet).
    latest: Option<(u64, Reading)>,
    pushes: u64,
    stats: SourceStats,
    /// The reader reported its link lost (cleared by the next push).
    down: bool,
    closed: bool,
}

struct Shared {
    name: String,
    channels: Vec<String>,
    slot: Mutex<Slot>,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        self.slot.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The pushing side. Dropping it closes the feed.
pub struct ExternalFeed {
    shared: Arc<Shared>,
    clock: Arc<dyn Clock>,
}

impl ExternalFeed {
    /// A feed named `name` (the column prefix, e.g. `"loadcell"`) with
    /// `channels`, stamping pushes with `clock`.
    pub fn new(
        name: &str,
        channels: &[&str],
        clock: Arc<dyn Clock>,
    ) -> Result<ExternalFeed, ExternalFeedError> {
        let bad = |why: String| Err(ExternalFeedError::Config(why));
        let plain =
            |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !plain(name) {
            return bad(format!(
                "name {name:?} must be non-empty letters, digits or '_'"
            ));
        }
        if channels.is_empty() {
            return bad(format!("feed {name:?} needs at least one channel"));
        }
        if let Some(c) = channels.iter().find(|c| !plain(c)) {
            return bad(format!(
                "channel {c:?} of feed {name:?} must be non-empty letters, digits or '_'"
            ));
        }
        let mut unique = channels.to_vec();
        unique.sort_unstable();
        unique.dedup();
        if unique.len() != channels.len() {
            return bad(format!(
                "channels of feed {name:?} must be unique: {channels:?}"
            ));
        }
        let slot = Slot {
            latest: None,
            pushes: 0,
            stats: SourceStats::default(),
            down: false,
            closed: false,
        };
        let shared = Shared {
            name: name.into(),
            channels: channels.iter().map(|c| c.to_string()).collect(),
            slot: Mutex::new(slot),
        };
        Ok(ExternalFeed {
            shared: Arc::new(shared),
            clock,
        })
    }

    pub fn name(&self) -> &str {
        &self.shared.name
    }
    pub fn channels(&self) -> &[String] {
        &self.shared.channels
    }

    /// A sampler-side reader of this feed. Any number may exist (a sampler
    /// reopened after a reconnect gets a fresh one); each sees the newest push.
    pub fn source(&self) -> ExternalSource {
        ExternalSource {
            shared: self.shared.clone(),
            latest: None,
            seen: 0,
        }
    }

    /// Store one reading, stamped now. `values` has one entry per channel;
    /// NaN marks a missing value (and sets [`flags::MISSING`]). `bits` are
    /// [`flags`] bits (saturated, fault, ...).
    pub fn push(&self, values: &[f64], bits: u32) -> Result<(), ExternalFeedError> {
        let name = || self.shared.name.clone();
        if values.len() != self.shared.channels.len() {
            return Err(ExternalFeedError::WrongLength {
                name: name(),
                expected: self.shared.channels.len(),
                got: values.len(),
            });
        }
        if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| v.is_infinite()) {
            return Err(ExternalFeedError::Infinite {
                name: name(),
                index,
                value,
            });
        }
        let mut bits = bits;
        if values.iter().any(|v| v.is_nan()) {
            bits |= flags::MISSING;
        }
        let host_ns = self.clock.now_ns();
        let mut slot = self.shared.lock();
        if slot.closed {
            return Err(ExternalFeedError::Closed { name: name() });
        }
        slot.pushes += 1;
        slot.stats.packets += 1;
        slot.down = false;
        let n = slot.pushes;
        slot.latest = Some((
            n,
            Reading {
                host_ns,
                device_us: None,
                values: values.to_vec(),
                flags: bits,
            },
        ));
        Ok(())
    }

    /// Add the reader's error counters.
    pub fn count(&self, counts: ExternalCounts) {
        let mut slot = self.shared.lock();
        slot.stats.malformed += counts.malformed;
        slot.stats.gaps += counts.gaps;
        slot.stats.crc_errors += counts.crc_errors;
        slot.stats.duplicates += counts.duplicates;
        slot.stats.reordered += counts.reordered;
    }

    /// The reader lost its link: polls fail (rows flagged disconnected and
    /// stale) until the next push.
    pub fn disconnected(&self) {
        let mut slot = self.shared.lock();
        if !slot.down {
            slot.down = true;
            slot.stats.disconnects += 1;
        }
    }

    /// No more pushes: every poll from now on fails as disconnected.
    pub fn close(&self) {
        let mut slot = self.shared.lock();
        if !slot.closed {
            slot.closed = true;
            slot.stats.disconnects += 1;
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> SourceStats {
        self.shared.lock().stats.clone()
    }

    /// Pushes accepted so far.
    pub fn pushes(&self) -> u64 {
        self.shared.lock().pushes
    }
}

impl Drop for ExternalFeed {
    fn drop(&mut self) {
        self.close();
    }
}

/// The sampler's side of an [`ExternalFeed`].
pub struct ExternalSource {
    shared: Arc<Shared>,
    latest: Option<Reading>,
    /// Push number of `latest`.
    seen: u64,
}

impl Source for ExternalSource {
    fn name(&self) -> &str {
        &self.shared.name
    }
    fn channels(&self) -> &[String] {
        &self.shared.channels
    }
    fn poll(&mut self, now_ns: u64) -> Result<(), SourceError> {
        let slot = self.shared.lock();
        if let Some((n, reading)) = &slot.latest {
            if *n != self.seen {
                self.seen = *n;
                let mut reading = reading.clone();
                // Pushed between the tick's wake-up and this poll: age 0, not negative.
                reading.host_ns = reading.host_ns.min(now_ns);
                self.latest = Some(reading);
            }
        }
        if slot.down || slot.closed {
            return Err(SourceError::Disconnected {
                name: self.shared.name.clone(),
            });
        }
        Ok(())
    }
    fn latest(&self) -> Option<&Reading> {
        self.latest.as_ref()
    }
    fn stats(&self) -> SourceStats {
        self.shared.lock().stats.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;

    fn feed(clock: Arc<VirtualClock>) -> ExternalFeed {
        ExternalFeed::new("loadcell", &["fx_n", "fy_n"], clock).unwrap()
    }

    #[test]
    fn a_push_is_stamped_on_arrival_and_taken_once() {
        let clock = VirtualClock::new(1_000);
        let feed = feed(clock.clone());
        let mut source = feed.source();
        source.poll(1_000).unwrap();
        assert!(source.latest().is_none(), "nothing pushed yet");
        feed.push(&[1.0, f64::NAN], flags::SATURATED).unwrap();
        clock.advance_to(5_000);
        source.poll(5_000).unwrap();
        let r = source.latest().unwrap();
        assert_eq!(
            (r.host_ns, r.values[0]),
            (1_000, 1.0),
            "stamped at the push, not at the poll"
        );
        assert_eq!(r.flags, flags::SATURATED | flags::MISSING);
        // Nothing new: the same reading, its age keeps growing.
        source.poll(9_000).unwrap();
        assert_eq!(source.latest().unwrap().host_ns, 1_000);
        assert_eq!(source.stats().packets, 1);
        // A second reader of the same feed sees the newest push too.
        let mut again = feed.source();
        again.poll(9_000).unwrap();
        assert_eq!(again.latest().unwrap().values[0], 1.0);
    }

    #[test]
    fn bad_pushes_are_refused_and_change_nothing() {
        let clock = VirtualClock::new(0);
        let feed = feed(clock);
        let mut source = feed.source();
        assert!(matches!(
            feed.push(&[1.0], 0),
            Err(ExternalFeedError::WrongLength {
                expected: 2,
                got: 1,
                ..
            })
        ));
        assert!(matches!(
            feed.push(&[f64::INFINITY, 0.0], 0),
            Err(ExternalFeedError::Infinite { index: 0, .. })
        ));
        source.poll(10).unwrap();
        assert!(source.latest().is_none());
        assert_eq!(feed.pushes(), 0);
        for (name, channels) in [
            ("", vec!["a"]),
            ("load cell", vec!["a"]),
            ("x", vec![]),
            ("x", vec!["a", "a"]),
            ("x", vec!["a.b"]),
        ] {
            assert!(
                ExternalFeed::new(name, &channels, VirtualClock::new(0)).is_err(),
                "{name:?} {channels:?}"
            );
        }
    }

    #[test]
    fn a_lost_or_closed_reader_polls_disconnected() {
        let clock = VirtualClock::new(0);
        let feed = feed(clock);
        let mut source = feed.source();
        feed.push(&[1.0, 2.0], 0).unwrap();
        feed.disconnected();
        feed.disconnected();
        assert!(matches!(
            source.poll(10),
            Err(SourceError::Disconnected { .. })
        ));
        assert_eq!(
            source.latest().unwrap().values,
            vec![1.0, 2.0],
            "the last value stays, flagged by the sampler"
        );
        feed.push(&[3.0, 4.0], 0).unwrap();
        source.poll(20).unwrap();
        feed.count(ExternalCounts {
            malformed: 2,
            gaps: 3,
            ..ExternalCounts::default()
        });
        let stats = source.stats();
        assert_eq!(
            (
                stats.packets,
                stats.malformed,
                stats.gaps,
                stats.disconnects
            ),
            (2, 2, 3, 1)
        );
        drop(feed);
        assert!(
            matches!(source.poll(30), Err(SourceError::Disconnected { .. })),
            "a dropped feed is a lost link"
        );
        assert_eq!(source.stats().disconnects, 2);
    }
}
