//! Fused recurrence bindings: `gru_forward`/`gru_backward` and `lstm_forward`/`lstm_backward` (GIL
//! released), for the autograd functions in `psg/models/fused_rnn.py`. The kernels live in `psg_nn`;
//! this file checks that the numpy arrays are contiguous float32, keeps each trace as an opaque object
//! and maps errors onto ValueError.
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use psg_nn::{Gru, GruTrace, Lstm, LstmTrace, Shape};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::arrays::c_slice;

type Array<'py> = Bound<'py, PyArrayDyn<f32>>;

/// What `gru_forward` keeps for `gru_backward` (opaque: the gates and states of every step).
#[pyclass(name = "GruTrace", module = "psg._psg_io", frozen)]
struct PyGruTrace(GruTrace);

/// What `lstm_forward` keeps for `lstm_backward` (opaque: the gates and states of every step).
#[pyclass(name = "LstmTrace", module = "psg._psg_io", frozen)]
struct PyLstmTrace(LstmTrace);

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The call's sizes from `gi` (T, B, G·H) for a cell of `gates` gates.
fn shape_of(gi: &PyReadonlyArrayDyn<'_, f32>, gates: usize) -> PyResult<Shape> {
    match *gi.shape() {
        [steps, batch, width] if width % gates == 0 => Ok(Shape {
            batch,
            steps,
            hidden: width / gates,
        }),
        _ => Err(PyValueError::new_err(format!(
            "gi must be (T, B, {gates}H), got shape {:?}",
            gi.shape()
        ))),
    }
}

/// `values` as a (T, B, width) array.
fn to_array(py: Python<'_>, values: Vec<f32>, shape: Shape, width: usize) -> PyResult<Array<'_>> {
    values
        .into_pyarray(py)
        .reshape(vec![shape.steps, shape.batch, width])
}

/// The recurrence of one GRU layer from h_0 = 0: gi (T, B, 3H) -> (output (T, B, H), trace), time-major.
#[pyfunction]
fn gru_forward<'py>(
    py: Python<'py>,
    gi: PyReadonlyArrayDyn<'py, f32>,
    w_hh: PyReadonlyArrayDyn<'py, f32>,
    b_hh: PyReadonlyArrayDyn<'py, f32>,
) -> PyResult<(Array<'py>, PyGruTrace)> {
    let shape = shape_of(&gi, 3)?;
    let gru = Gru {
        w_hh: c_slice("w_hh", &w_hh)?,
        b_hh: c_slice("b_hh", &b_hh)?,
    };
    let gi = c_slice("gi", &gi)?;
    let (out, trace) = py.detach(|| gru.forward(shape, gi)).map_err(value_error)?;
    Ok((to_array(py, out, shape, shape.hidden)?, PyGruTrace(trace)))
}

/// Gate gradients (dgi, dgh), each (T, B, 3H), given dL/d(output) (T, B, H); the weights must be
/// the ones the trace came from.
#[pyfunction]
fn gru_backward<'py>(
    py: Python<'py>,
    w_hh: PyReadonlyArrayDyn<'py, f32>,
    b_hh: PyReadonlyArrayDyn<'py, f32>,
    trace: &PyGruTrace,
    dout: PyReadonlyArrayDyn<'py, f32>,
) -> PyResult<(Array<'py>, Array<'py>)> {
    let gru = Gru {
        w_hh: c_slice("w_hh", &w_hh)?,
        b_hh: c_slice("b_hh", &b_hh)?,
    };
    let dout = c_slice("dout", &dout)?;
    let grads = py
        .detach(|| gru.backward(&trace.0, dout))
        .map_err(value_error)?;
    let shape = trace.0.shape;
    Ok((
        to_array(py, grads.dgi, shape, 3 * shape.hidden)?,
        to_array(py, grads.dgh, shape, 3 * shape.hidden)?,
    ))
}

/// The recurrence of one LSTM layer from h_0 = c_0 = 0: gi (T, B, 4H) -> (output (T, B, H), trace), time-major.
#[pyfunction]
fn lstm_forward<'py>(
    py: Python<'py>,
    gi: PyReadonlyArrayDyn<'py, f32>,
    w_hh: PyReadonlyArrayDyn<'py, f32>,
    b_hh: PyReadonlyArrayDyn<'py, f32>,
) -> PyResult<(Array<'py>, PyLstmTrace)> {
    let shape = shape_of(&gi, 4)?;
    let lstm = Lstm {
        w_hh: c_slice("w_hh", &w_hh)?,
        b_hh: c_slice("b_hh", &b_hh)?,
    };
    let gi = c_slice("gi", &gi)?;
    let (out, trace) = py.detach(|| lstm.forward(shape, gi)).map_err(value_error)?;
    Ok((to_array(py, out, shape, shape.hidden)?, PyLstmTrace(trace)))
}

/// The gate pre-activations' gradient (T, B, 4H), shared by the input and the recurrent side, given
/// dL/d(output) (T, B, H); the weights must be the ones the trace came from.
#[pyfunction]
fn lstm_backward<'py>(
    py: Python<'py>,
    w_hh: PyReadonlyArrayDyn<'py, f32>,
    b_hh: PyReadonlyArrayDyn<'py, f32>,
    trace: &PyLstmTrace,
    dout: PyReadonlyArrayDyn<'py, f32>,
) -> PyResult<Array<'py>> {
    let lstm = Lstm {
        w_hh: c_slice("w_hh", &w_hh)?,
        b_hh: c_slice("b_hh", &b_hh)?,
    };
    let dout = c_slice("dout", &dout)?;
    let da = py
        .detach(|| lstm.backward(&trace.0, dout))
        .map_err(value_error)?;
    let shape = trace.0.shape;
    to_array(py, da, shape, 4 * shape.hidden)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGruTrace>()?;
    m.add_class::<PyLstmTrace>()?;
    m.add_function(wrap_pyfunction!(gru_forward, m)?)?;
    m.add_function(wrap_pyfunction!(gru_backward, m)?)?;
    m.add_function(wrap_pyfunction!(lstm_forward, m)?)?;
    m.add_function(wrap_pyfunction!(lstm_backward, m)?)?;
    Ok(())
}
