//! Fused GRU recurrence bindings: `gru_forward` and `gru_backward` (GIL released), for the autograd
//! function in `psg/models/gru.py`. The kernel lives in `psg_nn`; this file checks that the numpy
//! arrays are contiguous float32, keeps the trace as an opaque object and maps errors onto ValueError.
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use psg_nn::{GruShape, GruTrace, Recurrence};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

type Array<'py> = Bound<'py, PyArrayDyn<f32>>;

/// What `gru_forward` keeps for `gru_backward` (opaque: the gates and states of every step).
#[pyclass(name = "GruTrace", module = "psg._psg_io", frozen)]
struct PyGruTrace(GruTrace);

fn slice<'a>(name: &str, a: &'a PyReadonlyArrayDyn<'_, f32>) -> PyResult<&'a [f32]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{name} must be a C-contiguous float32 array")))
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The recurrence of one layer from h_0 = 0: gi (B, T, 3H) -> (output (B, T, H), trace).
#[pyfunction]
fn gru_forward<'py>(
    py: Python<'py>,
    gi: PyReadonlyArrayDyn<'py, f32>,
    w_hh: PyReadonlyArrayDyn<'py, f32>,
    b_hh: PyReadonlyArrayDyn<'py, f32>,
) -> PyResult<(Array<'py>, PyGruTrace)> {
    let &[batch, steps, gates] = gi.shape() else {
        return Err(PyValueError::new_err(format!(
            "gi must be (B, T, 3H), got shape {:?}",
            gi.shape()
        )));
    };
    let shape = GruShape {
        batch,
        steps,
        hidden: gates / 3,
    };
    let rec = Recurrence {
        w_hh: slice("w_hh", &w_hh)?,
        b_hh: slice("b_hh", &b_hh)?,
    };
    let gi = slice("gi", &gi)?;
    let (out, trace) = py.detach(|| rec.forward(shape, gi)).map_err(value_error)?;
    let out = out
        .into_pyarray(py)
        .reshape(vec![batch, steps, shape.hidden])?;
    Ok((out, PyGruTrace(trace)))
}

/// Gate gradients (dgi, dgh), each (B, T, 3H), given dL/d(output) (B, T, H); the weights must be
/// the ones the trace came from.
#[pyfunction]
fn gru_backward<'py>(
    py: Python<'py>,
    w_hh: PyReadonlyArrayDyn<'py, f32>,
    b_hh: PyReadonlyArrayDyn<'py, f32>,
    trace: &PyGruTrace,
    dout: PyReadonlyArrayDyn<'py, f32>,
) -> PyResult<(Array<'py>, Array<'py>)> {
    let rec = Recurrence {
        w_hh: slice("w_hh", &w_hh)?,
        b_hh: slice("b_hh", &b_hh)?,
    };
    let dout = slice("dout", &dout)?;
    let grads = py
        .detach(|| rec.backward(&trace.0, dout))
        .map_err(value_error)?;
    let GruShape {
        batch,
        steps,
        hidden,
    } = trace.0.shape;
    let shape = vec![batch, steps, 3 * hidden];
    Ok((
        grads.dgi.into_pyarray(py).reshape(shape.clone())?,
        grads.dgh.into_pyarray(py).reshape(shape)?,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGruTrace>()?;
    m.add_function(wrap_pyfunction!(gru_forward, m)?)?;
    m.add_function(wrap_pyfunction!(gru_backward, m)?)?;
    Ok(())
}
