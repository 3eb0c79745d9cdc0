//! The typed Python exceptions and the conversion of every Rust crate's error into them.
//!
//! Hierarchy (created at module import, attributes of `dsreach`):
//! `DsreachError(Exception)`; `ModelError`, `GeometryError`, `ValueFunctionError`, `FilterError`,
//! `LearningError`, `SimulationError` (each also a `ValueError`); `DatasetError`; and for array
//! arguments `ShapeError` (a `ValueError`) and `DtypeError` (a `TypeError`). Each instance
//! carries the Rust error's message and, as `kind`, the name of its variant (e.g. `"NotFinite"`).

use pyo3::exceptions::{PyException, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// The exception classes, created once per interpreter by [`register`].
struct Classes {
    model: Py<PyType>,
    geometry: Py<PyType>,
    value: Py<PyType>,
    filter: Py<PyType>,
    learning: Py<PyType>,
    simulation: Py<PyType>,
    dataset: Py<PyType>,
    shape: Py<PyType>,
    dtype: Py<PyType>,
}

static CLASSES: PyOnceLock<Classes> = PyOnceLock::new();

/// Which class an error is raised as.
#[derive(Clone, Copy, Debug)]
pub enum Class {
    /// ds-models (building or evaluating a DS).
    Model,
    /// geometry (building an obstacle).
    Geometry,
    /// reach-value (building or evaluating V).
    Value,
    /// safety-qp (building a filter or running a tick).
    Filter,
    /// ds-learn (fitting, importing).
    Learning,
    /// closed-loop (a simulation's settings).
    Simulation,
    /// datasets (finding, reading, checking a file).
    Dataset,
    /// An array argument of the wrong shape.
    Shape,
    /// An array argument of a dtype that is not a real number.
    Dtype,
}

/// An error on its way to Python: a class, the message and the variant's name.
#[derive(Debug)]
pub enum Failure {
    /// A Rust error (or a check of this crate) with its class, message and variant name.
    Raised {
        /// The Python class.
        class: Class,
        /// The message (the Rust error's `Display`).
        message: String,
        /// The variant name (`Debug` up to the first non-identifier character).
        kind: String,
    },
    /// An error Python itself raised (conversion of an argument, numpy).
    Python(PyErr),
}

/// The result type of the binding functions.
pub type Result<T> = std::result::Result<T, Failure>;

impl Failure {
    /// A shape error naming the argument and what was expected.
    pub fn shape(message: impl Into<String>) -> Self {
        Failure::Raised {
            class: Class::Shape,
            message: message.into(),
            kind: "Shape".into(),
        }
    }

    /// A dtype error naming the argument and the dtype found.
    pub fn dtype(message: impl Into<String>) -> Self {
        Failure::Raised {
            class: Class::Dtype,
            message: message.into(),
            kind: "Dtype".into(),
        }
    }

    /// An error of this crate's own checks (a bad keyword value), raised as `class`.
    pub fn invalid(class: Class, kind: &str, message: impl Into<String>) -> Self {
        Failure::Raised {
            class,
            message: message.into(),
            kind: kind.into(),
        }
    }

    /// The same error with `context` in front of its message (e.g. the row of a batch).
    pub fn context(self, context: impl std::fmt::Display) -> Self {
        match self {
            Failure::Raised {
                class,
                message,
                kind,
            } => Failure::Raised {
                class,
                message: format!("{context}: {message}"),
                kind,
            },
            other => other,
        }
    }
}

fn variant_name(debug: &str) -> String {
    debug
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

fn raised<E: std::error::Error + std::fmt::Debug>(class: Class, e: &E) -> Failure {
    Failure::Raised {
        class,
        message: e.to_string(),
        kind: variant_name(&format!("{e:?}")),
    }
}

macro_rules! from_error {
    ($($ty:ty => $class:ident),* $(,)?) => {$(
        impl From<$ty> for Failure {
            fn from(e: $ty) -> Self {
                raised(Class::$class, &e)
            }
        }
    )*};
}

from_error!(
    ds_models::Error => Model,
    geometry::Error => Geometry,
    reach_value::Error => Value,
    safety_qp::Error => Filter,
    ds_learn::Error => Learning,
    closed_loop::Error => Simulation,
    datasets::Error => Dataset,
);

impl From<PyErr> for Failure {
    fn from(e: PyErr) -> Self {
        Failure::Python(e)
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> Self {
        match f {
            Failure::Python(e) => e,
            Failure::Raised {
                class,
                message,
                kind,
            } => Python::attach(|py| build(py, class, &message, &kind)),
        }
    }
}

fn build(py: Python<'_>, class: Class, message: &str, kind: &str) -> PyErr {
    let Some(classes) = CLASSES.get(py) else {
        // Only before module initialisation finished: fall back to the builtin classes.
        return match class {
            Class::Dtype => PyTypeError::new_err(message.to_owned()),
            _ => PyValueError::new_err(message.to_owned()),
        };
    };
    let ty = match class {
        Class::Model => &classes.model,
        Class::Geometry => &classes.geometry,
        Class::Value => &classes.value,
        Class::Filter => &classes.filter,
        Class::Learning => &classes.learning,
        Class::Simulation => &classes.simulation,
        Class::Dataset => &classes.dataset,
        Class::Shape => &classes.shape,
        Class::Dtype => &classes.dtype,
    };
    let make = || -> PyResult<PyErr> {
        let instance = ty.bind(py).call1((message,))?;
        instance.setattr("kind", kind)?;
        Ok(PyErr::from_value(instance))
    };
    make().unwrap_or_else(|e| e)
}

fn subclass<'py>(
    module: &Bound<'py, PyModule>,
    name: &str,
    doc: &str,
    bases: &[Bound<'py, PyAny>],
) -> PyResult<Py<PyType>> {
    let py = module.py();
    let namespace = PyDict::new(py);
    namespace.set_item("__doc__", doc)?;
    namespace.set_item("__module__", "dsreach")?;
    let ty = py
        .get_type::<PyType>()
        .call1((name, PyTuple::new(py, bases)?, namespace))?;
    module.add(name, &ty)?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

/// Creates the exception classes and adds them to the module.
pub fn register(module: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = module.py();
    let exception = py.get_type::<PyException>().into_any();
    let value_error = py.get_type::<PyValueError>().into_any();
    let type_error = py.get_type::<PyTypeError>().into_any();
    let base = subclass(
        module,
        "DsreachError",
        "Base class of every error raised by dsreach; `kind` names the Rust error variant.",
        &[exception],
    )?;
    let b = base.bind(py).clone().into_any();
    let with_value =
        |name: &str, doc: &str| subclass(module, name, doc, &[b.clone(), value_error.clone()]);
    let classes = Classes {
        model: with_value(
            "ModelError",
            "A DS or its certificate was rejected (ds-models).",
        )?,
        geometry: with_value("GeometryError", "An obstacle was rejected (geometry).")?,
        value: with_value(
            "ValueFunctionError",
            "A value function could not be built or evaluated (reach-value).",
        )?,
        filter: with_value(
            "FilterError",
            "A filter could not be built or could not run a tick (safety-qp).",
        )?,
        learning: with_value(
            "LearningError",
            "Learning or importing a DS failed (ds-learn).",
        )?,
        simulation: with_value(
            "SimulationError",
            "A closed-loop simulation's settings were rejected (closed-loop).",
        )?,
        dataset: subclass(
            module,
            "DatasetError",
            "A dataset file could not be found, read or checked (datasets).",
            std::slice::from_ref(&b),
        )?,
        shape: with_value("ShapeError", "An array argument has the wrong shape.")?,
        dtype: subclass(
            module,
            "DtypeError",
            "An array argument is not an array of real numbers.",
            &[b.clone(), type_error],
        )?,
    };
    // A second initialisation in the same interpreter keeps the first classes.
    let _ = CLASSES.set(py, classes);
    Ok(())
}
