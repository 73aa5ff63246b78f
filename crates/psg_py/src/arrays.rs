//! Reading numpy arrays as Rust slices.
use numpy::{Element, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::PyResult;

/// The values of a C-ordered array, borrowed. rust-numpy's `as_slice` also takes a Fortran-ordered
/// array (contiguous too, but its values in another order: a transposed array), which the kernels
/// would read wrongly; that is refused here.
pub fn c_slice<'a, T: Element>(name: &str, a: &'a PyReadonlyArrayDyn<'_, T>) -> PyResult<&'a [T]> {
    let not_c = || PyValueError::new_err(format!("{name} must be a C-contiguous float32 array"));
    if !a.is_c_contiguous() {
        return Err(not_c());
    }
    a.as_slice().map_err(|_| not_c())
}
