//! The Python exception hierarchy of `psg._psg_io`, and the helpers every
//! binding file uses to raise it:
//!
//! ```text
//! PsgError(Exception)                     = psg.PsgError, the root of every psg error
//! ├── ProtocolError                      bad frames, NACKs, protocol violations
//! ├── DeviceDisconnected(ConnectionError) EOF, unplugged device
//! ├── DeviceTimeout(TimeoutError)        no answer in time
//! │   └── PressureNotSettled             vented pressure never still for the atmospheric reference
//! ├── ConfigError(ValueError)            calibration / configuration values
//! └── SafetyError(ValueError)            refused duties (NaN, < 0, > 1, above the limit)
//! ```
//!
//! The classes with a built-in second base are made with Python's `type()`
//! (pyo3's `create_exception!` takes one base), once per interpreter. Every
//! core error type's mapping onto these classes is here, so that the same
//! Rust error raises the same Python exception from every binding.
use firmware_sim::{ConfigError as SimConfigError, ScheduleError};
use psg_io::error::{CalibrationError, FrameError};
use psg_io::external_source::ExternalFeedError;
use psg_io::psoc::PsocError;
use psg_io::sampler::SamplerError;
use psg_io::source::SourceError;
use psg_io::transport::TransportError;
use pyo3::exceptions::{PyConnectionError, PyException, PyTimeoutError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// Which exception class to raise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// `PsgError`, the base: for errors no subclass describes.
    Base,
    Protocol,
    Disconnected,
    Timeout,
    NotSettled,
    Config,
    Safety,
}

impl ErrorKind {
    const ALL: [ErrorKind; 7] = [
        ErrorKind::Base,
        ErrorKind::Protocol,
        ErrorKind::Disconnected,
        ErrorKind::Timeout,
        ErrorKind::NotSettled,
        ErrorKind::Config,
        ErrorKind::Safety,
    ];

    fn name(self) -> &'static str {
        match self {
            ErrorKind::Base => "PsgError",
            ErrorKind::Protocol => "ProtocolError",
            ErrorKind::Disconnected => "DeviceDisconnected",
            ErrorKind::Timeout => "DeviceTimeout",
            ErrorKind::NotSettled => "PressureNotSettled",
            ErrorKind::Config => "ConfigError",
            ErrorKind::Safety => "SafetyError",
        }
    }

    fn doc(self) -> &'static str {
        match self {
            ErrorKind::Base => "Base class of every error raised by psg.",
            ErrorKind::Protocol => {
                "A frame or reply that violates protocol v1 (bad CRC, malformed, NACK)."
            }
            ErrorKind::Disconnected => {
                "The device went away (EOF, unplugged); reconnecting is possible."
            }
            ErrorKind::Timeout => "The device did not answer in time.",
            ErrorKind::NotSettled => {
                "The vented pressure was not still within the timeout: no atmospheric reference was taken."
            }
            ErrorKind::Config => "A configuration or calibration value is invalid.",
            ErrorKind::Safety => {
                "A command was refused before sending because it is unsafe or invalid."
            }
        }
    }

    fn slot(self) -> &'static PyOnceLock<Py<PyType>> {
        static SLOTS: [PyOnceLock<Py<PyType>>; 7] = [
            PyOnceLock::new(),
            PyOnceLock::new(),
            PyOnceLock::new(),
            PyOnceLock::new(),
            PyOnceLock::new(),
            PyOnceLock::new(),
            PyOnceLock::new(),
        ];
        &SLOTS[self as usize]
    }
}

/// The class for `kind`, created on first use.
pub fn exception_type(py: Python<'_>, kind: ErrorKind) -> PyResult<Bound<'_, PyType>> {
    let ty = kind
        .slot()
        .get_or_try_init(py, || -> PyResult<Py<PyType>> {
            if kind == ErrorKind::Base {
                // One root for every psg error, Python's and ours: the pure-Python
                // `psg.PsgError` (always importable: it is this module's package).
                if let Ok(root) = py.import("psg").and_then(|m| m.getattr("PsgError")) {
                    return Ok(root.cast_into::<PyType>()?.unbind());
                }
            }
            let bases = match kind {
                ErrorKind::Base => PyTuple::new(py, [py.get_type::<PyException>()])?,
                ErrorKind::Protocol => PyTuple::new(py, [exception_type(py, ErrorKind::Base)?])?,
                ErrorKind::Disconnected => PyTuple::new(
                    py,
                    [
                        exception_type(py, ErrorKind::Base)?,
                        py.get_type::<PyConnectionError>(),
                    ],
                )?,
                ErrorKind::Timeout => PyTuple::new(
                    py,
                    [
                        exception_type(py, ErrorKind::Base)?,
                        py.get_type::<PyTimeoutError>(),
                    ],
                )?,
                ErrorKind::NotSettled => {
                    PyTuple::new(py, [exception_type(py, ErrorKind::Timeout)?])?
                }
                ErrorKind::Config | ErrorKind::Safety => PyTuple::new(
                    py,
                    [
                        exception_type(py, ErrorKind::Base)?,
                        py.get_type::<PyValueError>(),
                    ],
                )?,
            };
            let ns = PyDict::new(py);
            ns.set_item("__module__", "psg._psg_io")?;
            ns.set_item("__doc__", kind.doc())?;
            let made = py.get_type::<PyType>().call1((kind.name(), bases, ns))?;
            Ok(made.cast_into::<PyType>()?.unbind())
        })?;
    Ok(ty.bind(py).clone())
}

/// A new exception of `kind` with message `msg`.
pub fn new_err(kind: ErrorKind, msg: impl Into<String>) -> PyErr {
    let msg = msg.into();
    Python::attach(|py| match exception_type(py, kind) {
        Ok(ty) => PyErr::from_type(ty, msg),
        Err(e) => e,
    })
}

pub fn protocol_error(msg: impl Into<String>) -> PyErr {
    new_err(ErrorKind::Protocol, msg)
}

pub fn config_error(msg: impl Into<String>) -> PyErr {
    new_err(ErrorKind::Config, msg)
}

pub fn safety_error(msg: impl Into<String>) -> PyErr {
    new_err(ErrorKind::Safety, msg)
}

pub fn timeout_error(msg: impl Into<String>) -> PyErr {
    new_err(ErrorKind::Timeout, msg)
}

pub fn disconnected_error(msg: impl Into<String>) -> PyErr {
    new_err(ErrorKind::Disconnected, msg)
}

/// A rejected frame → `ProtocolError`.
pub fn frame_error(e: &FrameError) -> PyErr {
    protocol_error(e.to_string())
}

/// A calibration problem → `ConfigError` (the message names the field).
pub fn calibration_error(e: &CalibrationError) -> PyErr {
    config_error(e.to_string())
}

/// A transport failure: missing/busy/lost port → `DeviceDisconnected`.
pub fn transport_err(e: &TransportError) -> PyErr {
    match e {
        TransportError::NotFound { .. }
        | TransportError::Busy { .. }
        | TransportError::Disconnected => disconnected_error(e.to_string()),
        TransportError::BadUrl(_) => config_error(e.to_string()),
        TransportError::WriteTimeout(_) => timeout_error(e.to_string()),
        _ => new_err(ErrorKind::Base, e.to_string()),
    }
}

pub fn psoc_err(e: &PsocError) -> PyErr {
    match e {
        PsocError::Transport(t) => transport_err(t),
        PsocError::Timeout { .. } => timeout_error(e.to_string()),
        PsocError::Nack { .. } | PsocError::Protocol { .. } | PsocError::BoardChanged { .. } => {
            protocol_error(e.to_string())
        }
        PsocError::NotSettled(_) => new_err(ErrorKind::NotSettled, e.to_string()),
        PsocError::Safety(_) => safety_error(e.to_string()),
        PsocError::Calibration(c) => calibration_error(c),
        PsocError::Disconnected { .. } => disconnected_error(e.to_string()),
        _ => new_err(ErrorKind::Base, e.to_string()),
    }
}

pub fn source_err(e: &SourceError) -> PyErr {
    match e {
        SourceError::UnsupportedScheme { .. } | SourceError::BadUrl { .. } => {
            config_error(e.to_string())
        }
        SourceError::Disconnected { .. } => disconnected_error(e.to_string()),
        SourceError::Timeout { .. } => timeout_error(e.to_string()),
        SourceError::Protocol { .. } => protocol_error(e.to_string()),
        SourceError::Transport(t) => transport_err(t),
        _ => new_err(ErrorKind::Base, e.to_string()),
    }
}

pub fn sampler_err(e: &SamplerError) -> PyErr {
    match e {
        SamplerError::Config(_) | SamplerError::NoDevice => config_error(e.to_string()),
        SamplerError::Device(d) => psoc_err(d),
        SamplerError::Source(s) => source_err(s),
        _ => new_err(ErrorKind::Base, e.to_string()),
    }
}

/// A refused push: closed → `DeviceDisconnected`, anything else → `ConfigError`.
pub fn feed_err(e: ExternalFeedError) -> PyErr {
    match e {
        ExternalFeedError::Closed { .. } => disconnected_error(e.to_string()),
        _ => config_error(e.to_string()),
    }
}

/// An emulator configuration error → `ConfigError` (the message names the key).
pub fn cfg_err(e: SimConfigError) -> PyErr {
    config_error(e.to_string())
}

/// A refused duty schedule: an unsafe row → `SafetyError`, a bad shape → `ConfigError`.
pub fn schedule_err(e: &ScheduleError) -> PyErr {
    match e {
        ScheduleError::Unsafe { .. } => safety_error(e.to_string()),
        _ => config_error(e.to_string()),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    for kind in ErrorKind::ALL {
        m.add(kind.name(), exception_type(m.py(), kind)?)?;
    }
    Ok(())
}
