//! Fused self-attention bindings: `attention_forward`/`attention_backward` (GIL released), for the
//! autograd function in `psg/models/fused_attention.py`. The kernel lives in `psg_nn::attention`;
//! this file checks the arrays, keeps the trace as an opaque object and maps errors onto ValueError.
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use psg_nn::{attention_backward as backward, attention_forward as forward};
use psg_nn::{AttentionShape, AttentionTrace};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::arrays::c_slice;

type Array<'py> = Bound<'py, PyArrayDyn<f32>>;

/// What `attention_forward` keeps for `attention_backward` (opaque: every head's weights).
#[pyclass(name = "AttentionTrace", module = "psg._psg_io", frozen)]
struct PyAttentionTrace(AttentionTrace);

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Multi-head self-attention softmax(Q K^T / sqrt(d)) V of every head: qkv (B, T, 3D), [Q | K | V]
/// along the last axis -> (output (B, T, D), trace). With `causal`, step t attends to steps <= t.
#[pyfunction]
#[pyo3(signature = (qkv, heads, causal = false))]
fn attention_forward<'py>(
    py: Python<'py>,
    qkv: PyReadonlyArrayDyn<'py, f32>,
    heads: usize,
    causal: bool,
) -> PyResult<(Array<'py>, PyAttentionTrace)> {
    let shape = match *qkv.shape() {
        [batch, steps, width] if heads > 0 && width % (3 * heads) == 0 => AttentionShape {
            batch,
            steps,
            heads,
            head_dim: width / (3 * heads),
        },
        _ => {
            return Err(PyValueError::new_err(format!(
                "qkv must be (B, T, 3D) with D divisible by heads={heads}, got shape {:?}",
                qkv.shape()
            )))
        }
    };
    let qkv = c_slice("qkv", &qkv)?;
    let (y, trace) = py
        .detach(|| forward(shape, qkv, causal))
        .map_err(value_error)?;
    let width = shape.heads * shape.head_dim;
    let y = y
        .into_pyarray(py)
        .reshape(vec![shape.batch, shape.steps, width])?;
    Ok((y, PyAttentionTrace(trace)))
}

/// dL/d(qkv) (B, T, 3D) given dL/d(output) `dy` (B, T, D); `qkv` must be the forward's input.
#[pyfunction]
fn attention_backward<'py>(
    py: Python<'py>,
    trace: &PyAttentionTrace,
    qkv: PyReadonlyArrayDyn<'py, f32>,
    dy: PyReadonlyArrayDyn<'py, f32>,
) -> PyResult<Array<'py>> {
    let (qkv, dy) = (c_slice("qkv", &qkv)?, c_slice("dy", &dy)?);
    let dqkv = py
        .detach(|| backward(&trace.0, qkv, dy))
        .map_err(value_error)?;
    let s = trace.0.shape;
    dqkv.into_pyarray(py)
        .reshape(vec![s.batch, s.steps, 3 * s.heads * s.head_dim])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyAttentionTrace>()?;
    m.add_function(wrap_pyfunction!(attention_forward, m)?)?;
    m.add_function(wrap_pyfunction!(attention_backward, m)?)?;
    Ok(())
}
