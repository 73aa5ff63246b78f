//! DTW bindings: `dtw` for one pair, `dtw_batch` for many (GIL released).
//! The algorithm and its rules live in `psg_dtw`; this file converts numpy
//! arrays and maps `DtwError` onto `ValueError`.
use std::borrow::Cow;

use numpy::{
    AllowTypeChange, IntoPyArray, PyArray1, PyArrayLikeDyn, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use psg_dtw::{Band, Dtw, DtwError, Series, WarpPath};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

fn value_error(e: DtwError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn band(window: Option<usize>) -> Band {
    window.map_or(Band::Auto, Band::Width)
}

/// C-ordered values of an array, borrowed when it is already C-contiguous (a Fortran-ordered array is
/// contiguous too, with its values in another order: it is copied like any other view).
fn values<'a>(a: &'a PyReadonlyArrayDyn<'_, f64>) -> Cow<'a, [f64]> {
    match a.as_slice() {
        Ok(s) if a.is_c_contiguous() => Cow::Borrowed(s),
        _ => Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

/// (steps, channels) of a single series: `(T,)` is one channel, `(T, C)` is C.
fn series_shape(name: &str, shape: &[usize]) -> PyResult<(usize, usize)> {
    match *shape {
        [t] => Ok((t, 1)),
        [t, c] => Ok((t, c)),
        _ => Err(PyValueError::new_err(format!(
            "{name} must be (T,) or (T, C), got shape {shape:?}"
        ))),
    }
}

/// Path index arrays as int64, so offsets and differences cannot wrap.
fn path_arrays<'py>(
    py: Python<'py>,
    path: WarpPath,
) -> (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>) {
    let to_i64 = |v: Vec<usize>| {
        v.into_iter()
            .map(|x| x as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py)
    };
    (to_i64(path.prototype), to_i64(path.sample))
}

/// DTW of one pair. Returns the distance, or `(distance, prototype_idx, sample_idx)`
/// with `return_path=True`.
#[pyfunction]
#[pyo3(signature = (prototype, sample, *, window=None, return_path=false))]
fn dtw<'py>(
    py: Python<'py>,
    prototype: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    sample: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    window: Option<usize>,
    return_path: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (_, cp) = series_shape("prototype", prototype.shape())?;
    let (_, cs) = series_shape("sample", sample.shape())?;
    let (vp, vs) = (values(&prototype), values(&sample));
    let sp = Series::new(&vp, cp).map_err(value_error)?;
    let ss = Series::new(&vs, cs).map_err(value_error)?;
    let mut dtw = Dtw::new();
    if return_path {
        let mut path = WarpPath::default();
        let d = dtw
            .align(sp, ss, band(window), &mut path)
            .map_err(value_error)?;
        let (p, s) = path_arrays(py, path);
        Ok((d, p, s).into_pyobject(py)?.into_any())
    } else {
        let d = dtw.distance(sp, ss, band(window)).map_err(value_error)?;
        Ok(d.into_pyobject(py)?.into_any())
    }
}

/// Paths of a batch, concatenated: pair k is `prototype[offsets[k]..offsets[k+1]]`
/// (same for `sample`). One flat buffer instead of 2N small arrays keeps the
/// per-pair cost at the DTW itself.
#[derive(Default)]
struct FlatPaths {
    prototype: Vec<i64>,
    sample: Vec<i64>,
    offsets: Vec<i64>,
}

/// DTW of N pairs `prototypes[k]`, `samples[k]` (each `(N, T, C)`), without the GIL.
/// Returns distances `(N,)`, or with `return_path=True`
/// `(distances, prototype_idx, sample_idx, offsets)`, pair k's path being
/// `prototype_idx[offsets[k]:offsets[k+1]]`, `sample_idx[offsets[k]:offsets[k+1]]`.
#[pyfunction]
#[pyo3(signature = (prototypes, samples, *, window=None, return_path=false))]
fn dtw_batch<'py>(
    py: Python<'py>,
    prototypes: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    samples: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    window: Option<usize>,
    return_path: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (sp, ss) = (prototypes.shape().to_vec(), samples.shape().to_vec());
    let ([n, tp, cp], [ns, ts, cs]) = (sp.as_slice(), ss.as_slice()) else {
        return Err(PyValueError::new_err(format!(
            "prototypes and samples must be (N, T, C), got shapes {sp:?} and {ss:?}"
        )));
    };
    let (n, tp, ts, c) = (*n, *tp, *ts, *cp);
    if n != *ns || c != *cs {
        return Err(PyValueError::new_err(format!(
            "prototypes {sp:?} and samples {ss:?} need the same N and C"
        )));
    }
    let (vp, vs) = (values(&prototypes), values(&samples));
    let (vp, vs): (&[f64], &[f64]) = (&vp, &vs);
    let band = band(window);

    // Each pair's failure carries its index so the caller can find the bad row.
    let result = py.detach(
        move || -> Result<(Vec<f64>, FlatPaths), (usize, DtwError)> {
            let mut dtw = Dtw::new();
            let mut path = WarpPath::default();
            let mut distances = Vec::with_capacity(n);
            let mut flat = FlatPaths::default();
            if return_path {
                let guess = n * (tp.max(ts) + tp.min(ts) / 4);
                flat.prototype.reserve(guess);
                flat.sample.reserve(guess);
                flat.offsets.reserve(n + 1);
                flat.offsets.push(0);
            }
            for k in 0..n {
                let at = |e| (k, e);
                let a = Series::new(&vp[k * tp * c..(k + 1) * tp * c], c).map_err(at)?;
                let b = Series::new(&vs[k * ts * c..(k + 1) * ts * c], c).map_err(at)?;
                if return_path {
                    distances.push(dtw.align(a, b, band, &mut path).map_err(at)?);
                    flat.prototype
                        .extend(path.prototype.iter().map(|&x| x as i64));
                    flat.sample.extend(path.sample.iter().map(|&x| x as i64));
                    flat.offsets.push(flat.prototype.len() as i64);
                } else {
                    distances.push(dtw.distance(a, b, band).map_err(at)?);
                }
            }
            Ok((distances, flat))
        },
    );
    let (distances, flat) =
        result.map_err(|(k, e)| PyValueError::new_err(format!("pair {k}: {e}")))?;
    let distances = distances.into_pyarray(py);
    if !return_path {
        return Ok(distances.into_any());
    }
    let arrays = (
        distances,
        flat.prototype.into_pyarray(py),
        flat.sample.into_pyarray(py),
        flat.offsets.into_pyarray(py),
    );
    Ok(arrays.into_pyobject(py)?.into_any())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(dtw, m)?)?;
    m.add_function(wrap_pyfunction!(dtw_batch, m)?)?;
    Ok(())
}
