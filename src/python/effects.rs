//! A model's catalog effects and expression effects, to and from Python dicts.

use super::args::{float_arg, format_float, repr};
use super::errors::{invalid, to_pyerr};
use crate::error::PmillError as CoreError;
use crate::params::Model;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `m` with effect `name` added (defaults overridden by `params`), not yet validated as a
/// whole.
pub(crate) fn effect_added(m: &Model, name: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<Model> {
    let mut values: Vec<(String, f64)> = Vec::new();
    if let Some(p) = params {
        for (k, v) in p.iter() {
            let pname: String = k
                .extract()
                .map_err(|_| invalid(name, repr(&k), "parameter names are strings"))?;
            let x = float_arg(&format!("{name}.{pname}"), &v)?;
            values.push((pname, x));
        }
    }
    let refs: Vec<(&str, f64)> = values.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    let spec = crate::catalog::spec(name, &refs).map_err(to_pyerr)?;
    let mut out = m.clone();
    out.effects.retain(|e| e.name != name);
    out.effects.push(spec);
    Ok(out)
}

/// Set parameter `param` of the model's effect `effect` (path `effect.param`).
pub(crate) fn set_effect_param(m: &mut Model, effect: &str, param: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    let path = format!("{effect}.{param}");
    let x = float_arg(&path, v)?;
    let Some(spec) = m.effects.iter().find(|e| e.name == effect) else {
        return Err(to_pyerr(CoreError::UnknownName {
            what: "effect of this model (add it with with_effect first)".into(),
            name: effect.into(),
            valid: m.effects.iter().map(|e| e.name.clone()).collect::<Vec<_>>().join(", "),
        }));
    };
    let mut values: Vec<(&str, f64)> = spec.params.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    match values.iter_mut().find(|(k, _)| *k == param) {
        Some(slot) => slot.1 = x,
        None => values.push((param, x)),
    }
    let new = crate::catalog::spec(effect, &values).map_err(to_pyerr)?;
    for e in m.effects.iter_mut() {
        if e.name == effect {
            *e = new.clone();
        }
    }
    Ok(())
}

/// The value of parameter `p` of the model's effect `e` (path `e.p`).
pub(crate) fn effect_param_value(m: &Model, e: &str, p: &str) -> PyResult<f64> {
    let spec = m.effects.iter().find(|s| s.name == e).ok_or_else(|| {
        to_pyerr(CoreError::UnknownName {
            what: "effect of this model".into(),
            name: e.into(),
            valid: m.effects.iter().map(|s| s.name.clone()).collect::<Vec<_>>().join(", "),
        })
    })?;
    spec.get(p).ok_or_else(|| {
        to_pyerr(CoreError::UnknownName {
            what: format!("parameter of effect `{e}`"),
            name: p.into(),
            valid: spec
                .params
                .iter()
                .map(|(k, _)| k.clone())
                .collect::<Vec<_>>()
                .join(", "),
        })
    })
}

pub(crate) fn expressions_dict<'py>(py: Python<'py>, m: &Model) -> PyResult<Bound<'py, PyDict>> {
    use crate::expr::ExpressionKind;
    let d = PyDict::new(py);
    for e in &m.expressions {
        let x = PyDict::new(py);
        let names: &[&str] = match e.kind {
            ExpressionKind::Body => &["fx", "fy", "torque"],
            ExpressionKind::Contact => &["normal", "tangential"],
        };
        x.set_item(
            "kind",
            if e.kind == ExpressionKind::Body {
                "body"
            } else {
                "contact"
            },
        )?;
        for (n, t) in names.iter().zip(&e.terms) {
            x.set_item(*n, t)?;
        }
        let p = PyDict::new(py);
        for (k, v) in &e.params {
            p.set_item(k, *v)?;
        }
        x.set_item("params", p)?;
        d.set_item(&e.name, x)?;
    }
    Ok(d)
}

/// An expression spec from its parts; the kind follows from the terms given.
pub(crate) fn expression_spec(
    name: &str,
    body: [Option<String>; 3],
    contact: [Option<String>; 2],
    params: Option<&Bound<'_, PyDict>>,
) -> PyResult<crate::expr::ExpressionSpec> {
    use crate::expr::{ExpressionKind, ExpressionSpec};
    let is_body = body.iter().any(Option::is_some);
    let is_contact = contact.iter().any(Option::is_some);
    if is_body == is_contact {
        return Err(invalid(
            name,
            "(terms)",
            "give body terms (fx, fy, torque: N, N, N m) or contact terms (normal, tangential: N), not both or neither",
        ));
    }
    let terms: Vec<String> = if is_body {
        body.into_iter().map(|t| t.unwrap_or_else(|| "0".into())).collect()
    } else {
        contact.into_iter().map(|t| t.unwrap_or_else(|| "0".into())).collect()
    };
    let mut ps = Vec::new();
    if let Some(p) = params {
        for (k, v) in p.iter() {
            let pname: String = k.extract()?;
            ps.push((pname.clone(), float_arg(&format!("{name}.{pname}"), &v)?));
        }
    }
    Ok(ExpressionSpec {
        name: name.to_string(),
        kind: if is_body {
            ExpressionKind::Body
        } else {
            ExpressionKind::Contact
        },
        terms,
        params: ps,
    })
}

pub(crate) fn effects_dict<'py>(py: Python<'py>, m: &Model) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for e in &m.effects {
        let p = PyDict::new(py);
        for (k, v) in &e.params {
            p.set_item(k, *v)?;
        }
        d.set_item(&e.name, p)?;
    }
    Ok(d)
}

/// Replace the model's expression effects by the dict `v` (`{name: {kind, terms, params}}`).
pub(crate) fn set_expressions(m: &mut Model, name: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    let d = v
        .cast::<PyDict>()
        .map_err(|_| invalid(name, repr(v), "must be a dict {name: {kind, terms..., params}}"))?;
    m.expressions.clear();
    for (k, x) in d.iter() {
        let ename: String = k.extract()?;
        let x = x
            .cast::<PyDict>()
            .map_err(|_| invalid(&ename, repr(&x), "must be a dict"))?;
        let term = |key: &str| -> PyResult<Option<String>> {
            match x.get_item(key)? {
                Some(t) => Ok(Some(t.extract()?)),
                None => Ok(None),
            }
        };
        let params = match x.get_item("params")? {
            Some(p) => Some(
                p.cast_into::<PyDict>()
                    .map_err(|_| invalid(&ename, "params", "must be a dict"))?,
            ),
            None => None,
        };
        let spec = expression_spec(
            &ename,
            [term("fx")?, term("fy")?, term("torque")?],
            [term("normal")?, term("tangential")?],
            params.as_ref(),
        )?;
        m.expressions.push(spec);
    }
    Ok(())
}

/// Replace the model's catalog effects by the dict `v` (`{effect: {parameter: value}}`).
pub(crate) fn set_effects(m: &mut Model, name: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    let d = v
        .cast::<PyDict>()
        .map_err(|_| invalid(name, repr(v), "must be a dict {effect name: {parameter: value}}"))?;
    m.effects.clear();
    for (k, params) in d.iter() {
        let ename: String = k
            .extract()
            .map_err(|_| invalid(name, repr(&k), "effect names are strings"))?;
        *m = effect_added(
            m,
            &ename,
            Some(
                params
                    .cast::<PyDict>()
                    .map_err(|_| invalid(&ename, repr(&params), "must be a dict {parameter: value}"))?,
            ),
        )?;
    }
    Ok(())
}

/// `, effects={'name': {'param': value, …}, …}` for a model's repr ("" without effects).
pub(crate) fn effects_repr(m: &Model) -> String {
    if m.effects.is_empty() {
        return String::new();
    }
    let effs: Vec<String> = m
        .effects
        .iter()
        .map(|e| {
            let ps: Vec<String> = e
                .params
                .iter()
                .map(|(k, v)| format!("'{k}': {}", format_float(*v)))
                .collect();
            format!("'{}': {{{}}}", e.name, ps.join(", "))
        })
        .collect();
    format!(", effects={{{}}}", effs.join(", "))
}
