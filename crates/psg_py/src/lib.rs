//! The private native module `psg._psg_io`. One file per concern, each with a
//! `register` function; this file only assembles them. Keep logic in the core
//! crates: this layer converts types, releases the GIL around blocking calls
//! and maps errors onto the Python exception hierarchy (errors.rs).
use pyo3::prelude::*;

/// Rust's allocations in this module come from mimalloc: the recurrent kernels allocate traces of
/// hundreds of kB per call, which glibc's allocator maps and faults in afresh each time (a third of
/// an LSTM layer's forward at the quick inference model's size).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod dtw_py;
pub mod errors;
mod external_py;
mod peripherals_py;
mod protocol_py;
mod rnn_py;
mod rules_py;
mod sampler_py;
mod sensors_py;
mod sim_py;

#[pymodule]
fn _psg_io(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    dtw_py::register(m)?;
    errors::register(m)?;
    external_py::register(m)?;
    peripherals_py::register(m)?;
    protocol_py::register(m)?;
    rnn_py::register(m)?;
    rules_py::register(m)?;
    sampler_py::register(m)?;
    sensors_py::register(m)?;
    sim_py::register(m)?;
    Ok(())
}
