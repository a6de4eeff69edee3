//! The catalog of effects for Python: `effect_catalog` (names, descriptions, parameters)
//! and `effect_search` (how a diagnosis searches an effect on a model); and the core's
//! presets and statistics the analyses share: `paper_damping`, `batch_estimate`.

use super::errors::{guard, to_pyerr};
use super::model::PyModel;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The catalog of effects as a list of dicts: name, description, params
/// `{name: {"unit", "default", "lower", "upper", "description"}}`.
#[pyfunction]
pub fn effect_catalog<'py>(py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyList>> {
    let out = pyo3::types::PyList::empty(py);
    for e in crate::catalog::catalog() {
        let d = PyDict::new(py);
        d.set_item("name", e.name)?;
        d.set_item("description", e.description)?;
        let ps = PyDict::new(py);
        for p in e.params {
            let q = PyDict::new(py);
            q.set_item("unit", p.unit)?;
            q.set_item("default", p.default)?;
            q.set_item("lower", p.lower)?;
            q.set_item("upper", p.upper)?;
            q.set_item("description", p.description)?;
            ps.set_item(p.name, q)?;
        }
        d.set_item("params", ps)?;
        out.append(d)?;
    }
    Ok(out)
}

/// How a diagnosis searches effect `name` on `model`, from the catalog's metadata: a dict
/// `param`, `null` (None when the effect cannot be switched off, e.g. Hertz), `probe`,
/// `lower`, `upper` (SI), `log` (search on a log scale) and `is_parameter` (a mis-set model
/// parameter rather than missing physics).
#[pyfunction]
pub fn effect_search<'py>(py: Python<'py>, model: &Bound<'py, PyModel>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let s = guard(|| crate::catalog::search(name, &model.get().inner).map_err(to_pyerr))?;
    let d = PyDict::new(py);
    d.set_item("param", s.param)?;
    d.set_item("null", s.null)?;
    d.set_item("probe", s.probe)?;
    d.set_item("lower", s.lower)?;
    d.set_item("upper", s.upper)?;
    d.set_item("log", s.log)?;
    d.set_item("is_parameter", s.is_parameter)?;
    Ok(d)
}

/// Ĉn (N s m^-3) of the paper's presets by coefficient of restitution (0.5 → 700e6,
/// 0.3 → 1800e6); other values are an error.
#[pyfunction]
pub fn paper_damping(restitution: f64) -> PyResult<f64> {
    guard(|| crate::params::paper_damping(restitution).map_err(to_pyerr))
}

/// `(mean, standard error)` of per-revolution values, the error from up to 20 batch means
/// of consecutive revolutions (NaN below two values), as the core's summaries.
#[pyfunction]
pub fn batch_estimate(values: Vec<f64>) -> (f64, f64) {
    let e = crate::observe::batch_estimate(&values);
    (e.value, e.stderr)
}
