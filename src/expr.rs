//! User-defined effects without writing Rust: a body force/torque, or an extra contact force
//! term, given as expressions in named variables and evaluated inside the step.
//!
//! Expressions are parsed once by the `exmex` crate into flat expressions and evaluated
//! with a small array of values per ball (or per contact) per step; no Python code runs in
//! the step. The [`ExpressionSpec`] keeps the source text (it is what a checkpoint saves);
//! [`CompiledExpressions`] is rebuilt from it.
//!
//! Body variables (SI, integration-frame axes, positions relative to the vial centre):
//! `x, y, r` (m), `vx, vy` (m/s), `ux, uy` (m/s, velocity relative to the vial's own
//! material: floor and air), `spin` (rad/s), `mass` (kg), `radius` (m), `t` (s), `g0`
//! ([`crate::physics::GRAVITY`], 9.80665 m/s²). Contact variables: `overlap` (m), `vn` (m/s, approach speed), `vt` (m/s,
//! slip speed), `fn` (N, the law's normal force), `area` (m², contact area δa), `radius`
//! (m), `mass` (kg, effective mass of the pair), `wall` (1 for ball-wall, 0 for ball-ball),
//! `t` (s). User parameters (any other names) are given values in the spec.

use crate::error::{invalid, PmillError, Result};
use exmex::prelude::*;
use serde::{Deserialize, Serialize};

/// Where an expression effect acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExpressionKind {
    /// A force (`fx`, `fy`, N) and torque (`torque`, N m) on every ball.
    Body,
    /// Extra normal (`normal`, N, repulsive positive) and tangential (`tangential`, N, on
    /// ball i along t) force at every contact.
    Contact,
}

/// A user-defined effect: its expressions and parameter values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpressionSpec {
    /// A name for listings and errors.
    pub name: String,
    /// Body or contact.
    pub kind: ExpressionKind,
    /// Expressions: body `[fx, fy, torque]`, contact `[normal, tangential]`.
    pub terms: Vec<String>,
    /// User parameters (name, value), SI.
    pub params: Vec<(String, f64)>,
}

/// Names of the body variables, in slot order.
pub const BODY_VARS: [&str; 12] = [
    "x", "y", "r", "vx", "vy", "ux", "uy", "spin", "mass", "radius", "t", "g0",
];
/// Names of the contact variables, in slot order.
pub const CONTACT_VARS: [&str; 9] = ["overlap", "vn", "vt", "fn", "area", "radius", "mass", "wall", "t"];

const MAX_SLOTS: usize = 32;

#[derive(Debug, Clone)]
struct Term {
    expr: FlatEx<f64>,
    /// For each of the expression's variables (in its alphabetical order), the slot it reads.
    slots: Vec<usize>,
}

impl Term {
    #[inline]
    fn eval(&self, values: &[f64]) -> f64 {
        let mut args = [0.0f64; MAX_SLOTS];
        for (k, &s) in self.slots.iter().enumerate() {
            args[k] = values[s];
        }
        self.expr.eval(&args[..self.slots.len()]).unwrap_or(f64::NAN)
    }
}

/// One compiled expression effect.
#[derive(Debug, Clone)]
pub struct Compiled {
    /// Body or contact.
    pub kind: ExpressionKind,
    terms: Vec<Term>,
    /// Variable values: the kind's variables, then the user parameters.
    values: Vec<f64>,
}

/// All expression effects of a model, compiled.
#[derive(Debug, Clone, Default)]
pub struct CompiledExpressions {
    /// Body effects.
    pub body: Vec<Compiled>,
    /// Contact effects.
    pub contact: Vec<Compiled>,
}

impl CompiledExpressions {
    /// Compile every spec; errors name the effect, the term and what went wrong.
    pub fn new(specs: &[ExpressionSpec]) -> Result<Self> {
        let mut out = CompiledExpressions::default();
        for s in specs {
            let c = compile(s)?;
            match s.kind {
                ExpressionKind::Body => out.body.push(c),
                ExpressionKind::Contact => out.contact.push(c),
            }
        }
        Ok(out)
    }

    /// Whether there is nothing to evaluate.
    pub fn is_empty(&self) -> bool {
        self.body.is_empty() && self.contact.is_empty()
    }
}

impl Compiled {
    /// Body force and torque for one ball: values in [`BODY_VARS`] order.
    #[inline]
    pub fn body(&mut self, vars: &[f64; 12]) -> (f64, f64, f64) {
        self.values[..12].copy_from_slice(vars);
        (
            self.terms[0].eval(&self.values),
            self.terms[1].eval(&self.values),
            self.terms[2].eval(&self.values),
        )
    }

    /// Extra normal and tangential force at one contact: values in [`CONTACT_VARS`] order.
    #[inline]
    pub fn contact(&mut self, vars: &[f64; 9]) -> (f64, f64) {
        self.values[..9].copy_from_slice(vars);
        (self.terms[0].eval(&self.values), self.terms[1].eval(&self.values))
    }
}

fn compile(s: &ExpressionSpec) -> Result<Compiled> {
    let (vars, names): (&[&str], &[&str]) = match s.kind {
        ExpressionKind::Body => (&BODY_VARS, &["fx", "fy", "torque"]),
        ExpressionKind::Contact => (&CONTACT_VARS, &["normal", "tangential"]),
    };
    if s.terms.len() != names.len() {
        return Err(invalid(
            &format!("{}.terms", s.name),
            s.terms.len(),
            &format!("must give {} expressions: {}", names.len(), names.join(", ")),
        ));
    }
    let mut slot_names: Vec<String> = vars.iter().map(|v| v.to_string()).collect();
    let mut values = vec![0.0; vars.len()];
    for (k, v) in &s.params {
        if vars.contains(&k.as_str()) {
            return Err(invalid(
                &format!("{}.{k}", s.name),
                v,
                "is a variable of the step and cannot be a parameter",
            ));
        }
        if !v.is_finite() {
            return Err(invalid(&format!("{}.{k}", s.name), v, "must be finite"));
        }
        slot_names.push(k.clone());
        values.push(*v);
    }
    if slot_names.len() > MAX_SLOTS {
        return Err(invalid(
            &format!("{}.params", s.name),
            s.params.len(),
            &format!("at most {} parameters", MAX_SLOTS - vars.len()),
        ));
    }
    let mut terms = Vec::new();
    for (text, tname) in s.terms.iter().zip(names) {
        let field = format!("{}.{tname}", s.name);
        let expr = FlatEx::<f64>::parse(text)
            .map_err(|e| invalid(&field, format!("{text:?}"), &format!("does not parse: {e}")))?;
        let mut slots = Vec::new();
        for v in expr.var_names() {
            match slot_names.iter().position(|n| n == v) {
                Some(k) => slots.push(k),
                None => {
                    return Err(PmillError::UnknownName {
                        what: format!("variable in `{field}`"),
                        name: v.clone(),
                        valid: slot_names.join(", "),
                    })
                }
            }
        }
        terms.push(Term { expr, slots });
    }
    Ok(Compiled {
        kind: s.kind,
        terms,
        values,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_expression_evaluates_with_parameters() {
        let spec = ExpressionSpec {
            name: "drag".into(),
            kind: ExpressionKind::Body,
            terms: vec!["-c*ux".into(), "-c*uy".into(), "0".into()],
            params: vec![("c".into(), 0.5)],
        };
        let mut c = CompiledExpressions::new(&[spec]).unwrap();
        let mut vars = [0.0; 12];
        vars[5] = 2.0; // ux
        vars[6] = -1.0; // uy
        let (fx, fy, tq) = c.body[0].body(&vars);
        assert_eq!((fx, fy, tq), (-1.0, 0.5, 0.0));
    }

    #[test]
    fn unknown_variable_and_bad_syntax_are_named() {
        let bad = ExpressionSpec {
            name: "e".into(),
            kind: ExpressionKind::Contact,
            terms: vec!["k*overlap".into(), "0".into()],
            params: vec![],
        };
        let err = CompiledExpressions::new(&[bad]).unwrap_err().to_string();
        assert!(err.contains("`k`") && err.contains("overlap"), "{err}");
        let bad = ExpressionSpec {
            name: "e".into(),
            kind: ExpressionKind::Contact,
            terms: vec!["(overlap".into(), "0".into()],
            params: vec![],
        };
        let err = CompiledExpressions::new(&[bad]).unwrap_err().to_string();
        assert!(err.contains("e.normal"), "{err}");
    }
}
