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

/// mimalloc's `mi_option_purge_delay` (its place in `mi_option_e`, mimalloc.h; the sys crate leaves
/// it unnamed): how long, in ms, a freed page stays mapped before it goes back to the OS.
const PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Keeps the pages that freed buffers leave mapped, so that the recurrent kernels' next call does not
/// fault them in again: a training step frees and reallocates the same traces, every few ms to every
/// few s. The module's memory is then its peak. A `MIMALLOC_PURGE_DELAY` in the environment wins.
fn keep_freed_pages() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_some() {
        return;
    }
    // SAFETY: a plain call into mimalloc's option table, made once at import, under the GIL.
    unsafe { libmimalloc_sys::mi_option_set(PURGE_DELAY, -1) }
}

mod arrays;
mod attention_py;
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
    keep_freed_pages();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    attention_py::register(m)?;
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
