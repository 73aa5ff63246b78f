//! `psg._psg_io.ExternalFeed`: a sampler source whose readings are pushed
//! from Python (a thread reading python-can, say). The slot and its stats
//! live in `psg_io::external_source`; a push takes a Rust mutex for a copy
//! and never waits on the sampler thread.
use std::sync::Arc;

use psg_io::clock::MonotonicClock;
use psg_io::external_source::{ExternalCounts, ExternalFeed, ExternalSource};
use psg_io::source::flags;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::feed_err;

/// A source fed from Python: pass it as ``Sampler(port, loadcell=feed)`` and
/// call ``push`` from any thread for each new reading. Pushes are stamped on
/// CLOCK_MONOTONIC (the real-time sampler's clock) as they arrive, so the
/// sampler's age of the value is the reading's own; a reader that stops
/// pushing shows as a growing age, and the sampler flags the value stale.
#[pyclass(name = "ExternalFeed", module = "psg._psg_io", frozen)]
pub struct PyExternalFeed {
    inner: ExternalFeed,
}

impl PyExternalFeed {
    /// A new sampler-side reader of this feed.
    pub fn source(&self) -> ExternalSource {
        self.inner.source()
    }
}

#[pymethods]
impl PyExternalFeed {
    #[new]
    fn new(name: &str, channels: Vec<String>) -> PyResult<Self> {
        let channels: Vec<&str> = channels.iter().map(String::as_str).collect();
        let inner = ExternalFeed::new(
            name,
            &channels,
            MonotonicClock::new() as Arc<dyn psg_io::clock::Clock>,
        )
        .map_err(feed_err)?;
        Ok(PyExternalFeed { inner })
    }

    /// Store one reading (one value per channel, NaN = missing), stamped now.
    /// ConfigError (nothing stored) on a wrong count or an infinite value;
    /// DeviceDisconnected after ``close()``.
    #[pyo3(signature = (values, *, saturated = false, fault = false))]
    fn push(&self, values: Vec<f64>, saturated: bool, fault: bool) -> PyResult<()> {
        let mut bits = 0;
        if saturated {
            bits |= flags::SATURATED;
        }
        if fault {
            bits |= flags::FAULT;
        }
        self.inner.push(&values, bits).map_err(feed_err)
    }

    /// Add to the reader's error counters (they show in the sampler's stats).
    #[pyo3(signature = (*, malformed = 0, gaps = 0, crc_errors = 0, duplicates = 0, reordered = 0))]
    fn count(&self, malformed: u64, gaps: u64, crc_errors: u64, duplicates: u64, reordered: u64) {
        self.inner.count(ExternalCounts {
            malformed,
            gaps,
            crc_errors,
            duplicates,
            reordered,
        });
    }

    /// The reader lost its link: rows are flagged disconnected until the next push.
    fn disconnected(&self) {
        self.inner.disconnected();
    }

    /// No more pushes; the sampler sees the source disconnected from now on.
    fn close(&self) {
        self.inner.close();
    }

    /// Counters: packets (pushes), malformed, gaps, crc_errors, disconnects, duplicates, reordered.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        d.set_item("packets", s.packets)?;
        d.set_item("malformed", s.malformed)?;
        d.set_item("gaps", s.gaps)?;
        d.set_item("crc_errors", s.crc_errors)?;
        d.set_item("disconnects", s.disconnects)?;
        d.set_item("duplicates", s.duplicates)?;
        d.set_item("reordered", s.reordered)?;
        Ok(d)
    }

    /// The column prefix (``loadcell``).
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// Channel names, the order of ``push`` values.
    #[getter]
    fn channels(&self) -> Vec<String> {
        self.inner.channels().to_vec()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyExternalFeed>()?;
    Ok(())
}
