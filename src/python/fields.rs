//! The field machinery of `pmill_rs.Model`: the [`model_class!`] generator that turns the
//! field table of `model.rs` into the field list, the generic get and set, and one getter
//! per field, and the conversion of name-valued fields. The keyword application built on
//! the generated items lives beside the table, in `model.rs`; this module imports nothing
//! from it (the expansion's names resolve where the table is).

use super::args::{repr, Arg};
use super::errors::invalid;
use pyo3::prelude::*;

/// `rpm` is accepted wherever `arm_speed` is (as an alternative, not together).
pub(crate) const RPM: &str = "rpm";

/// The field table and the class's methods: see the module docs. Each row is
/// `docs name: type [unit] get |model| value, set |model, name, value| statement;`.
macro_rules! model_class {
    (
        fields {
            $( $(#[doc = $doc:literal])* $field:ident : $ty:ty [$unit:literal]
               get |$gm:ident| $get:expr, set |$sm:ident, $sn:ident, $sv:ident| $set:expr; )*
        }
        derived {
            $( $(#[doc = $ddoc:literal])* $dname:ident : $dty:ty = |$dm:ident| $dget:expr; )*
        }
        methods { $($methods:tt)* }
    ) => {
        /// One settable field: name and unit (for docs, errors and tables).
        pub const FIELDS: &[(&str, &str)] = &[$((stringify!($field), $unit)),*];

        /// The value of field `name` (or `rpm`).
        pub(crate) fn get(m: &Model, name: &str) -> Option<Val> {
            match name {
                $(stringify!($field) => {
                    let $gm = m;
                    Some(Val::from($get))
                })*
                RPM => Some(Val::F(m.mill.arm_speed * 60.0 / (2.0 * PI))),
                _ => None,
            }
        }

        /// Set field `name` from a Python value; `Ok(false)` when it is not a field.
        pub(crate) fn set_field(m: &mut Model, name: &str, value: &Bound<'_, PyAny>) -> PyResult<bool> {
            match name {
                $(stringify!($field) => {
                    // The field's unit goes with its name, for the conversions' messages.
                    let ($sm, $sn, $sv) = (&mut *m, Arg::new(name, $unit), value);
                    $set;
                })*
                _ => return Ok(false),
            }
            Ok(true)
        }

        #[pymethods]
        impl PyModel {
            $(
                $(#[doc = $doc])*
                #[getter]
                fn $field(&self) -> $ty {
                    let $gm = &self.inner;
                    $get
                }
            )*
            $(
                $(#[doc = $ddoc])*
                #[getter]
                fn $dname(&self) -> $dty {
                    let $dm = &self.inner;
                    $dget
                }
            )*
            $($methods)*
        }
    };
}

/// A name (string) for field `arg`, one of `valid`.
pub(crate) fn name_arg<'a>(arg: impl Into<Arg<'a>>, v: &Bound<'_, PyAny>, valid: &str) -> PyResult<String> {
    let name = arg.into().name;
    v.extract()
        .map_err(|_| invalid(name, repr(v), &format!("must be a string: one of {valid}")))
}
