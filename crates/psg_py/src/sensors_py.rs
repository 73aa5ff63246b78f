//! Calibration bindings: load/hash a board calibration and convert numpy arrays
//! of raw counts to physical units. The models live in `psg_io::sensors`.
use numpy::{
    IntoPyArray, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use psg_io::protocol::{RawSample, MAX_CHANNELS};
use psg_io::sensors::{Calibration, SensorModel};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{calibration_error, config_error};
use crate::protocol_py::info_from_dict;

/// A board calibration (per-channel pressure sensor, flex sensor and regulator units).
#[pyclass(name = "Calibration", module = "psg._psg_io", frozen)]
pub struct PyCalibration {
    pub inner: Calibration,
}

/// Raw count columns checked for shape: supply (n,), the rest (n, k).
struct RawColumns<'a> {
    supply: PyReadonlyArray1<'a, u16>,
    pressure: PyReadonlyArray2<'a, u16>,
    flex: PyReadonlyArray2<'a, u16>,
    monitor: PyReadonlyArray2<'a, u16>,
    duty: PyReadonlyArray2<'a, u16>,
}

impl RawColumns<'_> {
    fn shape(&self) -> PyResult<(usize, usize)> {
        let n = self.supply.len();
        let k = self.pressure.shape()[1];
        for (name, a) in [
            ("pressure", &self.pressure),
            ("flex", &self.flex),
            ("monitor", &self.monitor),
            ("duty", &self.duty),
        ] {
            if a.shape() != [n, k] {
                return Err(config_error(format!(
                    "{name} has shape {:?}, expected ({n}, {k}) like pressure with supply's length",
                    a.shape()
                )));
            }
        }
        if k == 0 || k > MAX_CHANNELS {
            return Err(config_error(format!(
                "channel count {k} is outside 1..={MAX_CHANNELS}"
            )));
        }
        Ok((n, k))
    }

    fn row(&self, i: usize, k: usize) -> RawSample {
        let get = |a: &PyReadonlyArray2<'_, u16>| {
            let v = a.as_array();
            let mut out = [0u16; MAX_CHANNELS];
            for (c, o) in out.iter_mut().enumerate().take(k) {
                *o = v[[i, c]];
            }
            out
        };
        RawSample {
            n_channels: k as u8,
            flags: 0,
            supply: self.supply.as_array()[i],
            pressure: get(&self.pressure),
            flex: get(&self.flex),
            monitor: get(&self.monitor),
            duty: get(&self.duty),
        }
    }
}

fn model(cal: &Calibration, info: &Bound<'_, PyDict>) -> PyResult<SensorModel> {
    SensorModel::new(cal.clone(), info_from_dict(info)?).map_err(|e| calibration_error(&e))
}

#[pymethods]
impl PyCalibration {
    /// Datasheet-nominal calibration for `n_channels` channels (1..=6).
    #[staticmethod]
    #[pyo3(signature = (n_channels = 3))]
    fn default_gripper(n_channels: usize) -> PyResult<Self> {
        if n_channels == 0 || n_channels > MAX_CHANNELS {
            return Err(config_error(format!(
                "n_channels must be 1..={MAX_CHANNELS}, got {n_channels}"
            )));
        }
        Ok(PyCalibration {
            inner: Calibration::default_gripper(n_channels),
        })
    }

    /// Loads a `.json` file as JSON, anything else as TOML. Raises ConfigError naming the field.
    #[staticmethod]
    fn from_path(path: std::path::PathBuf) -> PyResult<Self> {
        Calibration::from_path(&path)
            .map(|inner| PyCalibration { inner })
            .map_err(|e| calibration_error(&e))
    }

    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        Calibration::from_toml_str(text)
            .map(|inner| PyCalibration { inner })
            .map_err(|e| calibration_error(&e))
    }

    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Calibration::from_json_str(text)
            .map(|inner| PyCalibration { inner })
            .map_err(|e| calibration_error(&e))
    }

    /// SHA-256 hex of the canonical JSON (what the dataset records).
    fn hash(&self) -> String {
        self.inner.hash()
    }

    fn to_toml(&self) -> String {
        self.inner.to_toml_string()
    }

    /// Canonical JSON (every field, defaults filled in).
    fn to_json(&self) -> String {
        self.inner.canonical_json()
    }

    #[getter]
    fn n_channels(&self) -> usize {
        self.inner.channels.len()
    }

    #[getter]
    fn max_pressure_kpa(&self) -> f64 {
        self.inner.max_pressure_kpa
    }

    #[getter]
    fn atmospheric_kpa(&self) -> Option<f64> {
        self.inner.atmospheric_kpa
    }

    #[getter]
    fn board(&self) -> String {
        self.inner.board.clone()
    }

    /// Highest duty (0..1) for `channel`: the one whose set point is `max_pressure_kpa`.
    fn max_safe_duty(&self, channel: usize, pwm_high_v: f64) -> f64 {
        self.inner.max_safe_duty(channel, pwm_high_v)
    }

    /// Gauge reference per channel (kPa absolute) from vented samples (all duties 0).
    fn capture_atmospheric<'py>(
        &self,
        py: Python<'py>,
        info: &Bound<'py, PyDict>,
        supply: PyReadonlyArray1<'py, u16>,
        pressure: PyReadonlyArray2<'py, u16>,
        duty: PyReadonlyArray2<'py, u16>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let mut m = model(&self.inner, info)?;
        let flex = pressure.clone();
        let monitor = pressure.clone();
        let cols = RawColumns {
            supply,
            pressure,
            flex,
            monitor,
            duty,
        };
        let (n, k) = cols.shape()?;
        let rows: Vec<RawSample> = (0..n).map(|i| cols.row(i, k)).collect();
        let atm = m
            .capture_atmospheric(&rows)
            .map_err(|e| calibration_error(&e))?;
        Ok(atm[..k].to_vec().into_pyarray(py))
    }

    /// Converts raw counts to physical units. `supply` is (n,), the others (n, k)
    /// uint16; `atmospheric_kpa` (per channel or one value) overrides the file's
    /// gauge reference. Returns float64 arrays: supply_v (n,), pressure_kpa,
    /// pressure_abs_kpa, flex_v, flex_ohm, bend_deg, monitor_kpa, duty, set_kpa
    /// (n, k) and the bool array pressure_saturated (n, k).
    #[pyo3(signature = (info, supply, pressure, flex, monitor, duty, *, atmospheric_kpa = None))]
    #[allow(clippy::too_many_arguments)]
    fn convert<'py>(
        &self,
        py: Python<'py>,
        info: &Bound<'py, PyDict>,
        supply: PyReadonlyArray1<'py, u16>,
        pressure: PyReadonlyArray2<'py, u16>,
        flex: PyReadonlyArray2<'py, u16>,
        monitor: PyReadonlyArray2<'py, u16>,
        duty: PyReadonlyArray2<'py, u16>,
        atmospheric_kpa: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut m = model(&self.inner, info)?;
        let cols = RawColumns {
            supply,
            pressure,
            flex,
            monitor,
            duty,
        };
        let (n, k) = cols.shape()?;
        if let Some(atm) = atmospheric_kpa {
            let mut a = m.atmospheric_kpa();
            match atm.len() {
                1 => a = [atm[0]; MAX_CHANNELS],
                l if l == k => a[..k].copy_from_slice(&atm),
                l => {
                    return Err(config_error(format!(
                        "atmospheric_kpa has {l} values for {k} channels"
                    )))
                }
            }
            m.set_atmospheric_kpa(a);
        }
        let mut supply_v = Vec::with_capacity(n);
        let mut cols_f: [Vec<f64>; 8] = Default::default();
        let mut saturated = Vec::with_capacity(n * k);
        for i in 0..n {
            let p = m.convert(&cols.row(i, k));
            supply_v.push(p.supply_v);
            for (col, src) in cols_f.iter_mut().zip([
                &p.pressure_kpa,
                &p.pressure_abs_kpa,
                &p.flex_v,
                &p.flex_ohm,
                &p.bend_deg,
                &p.monitor_kpa,
                &p.duty,
                &p.set_kpa,
            ]) {
                col.extend_from_slice(&src[..k]);
            }
            saturated.extend_from_slice(&p.pressure_saturated[..k]);
        }
        let d = PyDict::new(py);
        d.set_item("supply_v", supply_v.into_pyarray(py))?;
        let names = [
            "pressure_kpa",
            "pressure_abs_kpa",
            "flex_v",
            "flex_ohm",
            "bend_deg",
            "monitor_kpa",
            "duty",
            "set_kpa",
        ];
        for (name, col) in names.into_iter().zip(cols_f) {
            d.set_item(name, col.into_pyarray(py).reshape([n, k])?)?;
        }
        d.set_item(
            "pressure_saturated",
            saturated.into_pyarray(py).reshape([n, k])?,
        )?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Calibration(board={:?}, n_channels={}, max_pressure_kpa={}, hash={})",
            self.inner.board,
            self.inner.channels.len(),
            self.inner.max_pressure_kpa,
            &self.inner.hash()[..12]
        )
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCalibration>()?;
    Ok(())
}
