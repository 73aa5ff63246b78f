//! Rules Python needs that are defined once in `psg_io`, exported as data:
//! the sampler's row-flag bits (`ROW_FLAGS`), the features a rig records and
//! their sampler columns (`feature_names`, `feature_columns`, `duty_columns`), the load cell's
//! channels (`LOADCELL_CHANNELS`) and the ModemManager hint
//! (`MODEM_MANAGER_HINT`). Python reads these instead of copying them, and
//! tests/test_stubs.py fails if the stub and the module disagree.
use psg_io::features::{commanded_duty_columns, rig_features, ROBOTS};
use psg_io::loadcell;
use psg_io::sampler::row_flags;
use psg_io::transport::MODEM_MANAGER_HINT;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::config_error;

fn features(robot: &str) -> PyResult<Vec<(String, String)>> {
    rig_features(robot).ok_or_else(|| {
        config_error(format!(
            "unknown robot {robot:?}; known: {}",
            ROBOTS.join(", ")
        ))
    })
}

/// The dataset features a recording of `robot` ("psg", "psf") has, in column order.
#[pyfunction]
fn feature_names(robot: &str) -> PyResult<Vec<String>> {
    Ok(features(robot)?.into_iter().map(|(f, _)| f).collect())
}

/// Feature name -> the sampler column it is recorded from, for `robot`.
#[pyfunction]
fn feature_columns<'py>(py: Python<'py>, robot: &str) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (feature, column) in features(robot)? {
        d.set_item(feature, column)?;
    }
    Ok(d)
}

/// The sampler columns of the commanded duties of `n_channels` channels (`psoc.cmd_duty0` ...).
#[pyfunction]
fn duty_columns(n_channels: usize) -> PyResult<Vec<String>> {
    if !(1..=psg_io::protocol::MAX_CHANNELS).contains(&n_channels) {
        return Err(config_error(format!(
            "n_channels = {n_channels} is outside 1..={}",
            psg_io::protocol::MAX_CHANNELS
        )));
    }
    Ok(commanded_duty_columns(n_channels))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let flags = PyDict::new(m.py());
    for (name, bits) in row_flags::ALL {
        flags.set_item(name, bits)?;
    }
    m.add("ROW_FLAGS", flags)?;
    m.add("LOADCELL_CHANNELS", loadcell::CHANNELS.to_vec())?;
    m.add("MODEM_MANAGER_HINT", MODEM_MANAGER_HINT)?;
    m.add_function(wrap_pyfunction!(feature_names, m)?)?;
    m.add_function(wrap_pyfunction!(feature_columns, m)?)?;
    m.add_function(wrap_pyfunction!(duty_columns, m)?)?;
    Ok(())
}
