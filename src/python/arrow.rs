//! Collision events and departures as Arrow record batches. Every column is SI, with its
//! unit in the field metadata (`{"unit": ...}`); an empty batch still carries the schema.
//! The batches leave through pyo3-arrow's `PyRecordBatch`, which implements the Arrow
//! PyCapsule interface (`__arrow_c_array__`), so `polars.DataFrame(batch)` and
//! `pyarrow.record_batch(batch)` ingest them.

use crate::contact::{CollisionEvent, WALL};
use crate::dissipation::Dissipation;
use crate::observe::Departure;
use crate::sim::TrajectorySample;
use arrow_array::builder::{BooleanBuilder, Float64Builder, StringBuilder, UInt32Builder};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{ArrowError, DataType, Field, Schema, SchemaRef};
use std::collections::HashMap;
use std::sync::{Arc, OnceLock};

fn field(name: &str, dt: DataType, nullable: bool, unit: &str, doc: &str) -> Field {
    let mut md = HashMap::new();
    md.insert("unit".to_string(), unit.to_string());
    md.insert("description".to_string(), doc.to_string());
    Field::new(name, dt, nullable).with_metadata(md)
}

/// Where an event column's values come from.
#[derive(Clone, Copy)]
enum Source {
    /// A field of the episode.
    Field(fn(&CollisionEvent) -> f64),
    /// Dissipation channel k ([`Dissipation::NAMES`] order).
    Channel(usize),
}

/// One float column of the event table.
struct EventFloat {
    name: &'static str,
    unit: &'static str,
    doc: &'static str,
    source: Source,
}

/// The float columns after `kind`, `ball_i`, `ball_j`, in schema order: the episode's
/// kinematics, then the dissipation channels as [`Dissipation`] lists them, with the
/// tangential sum (dashpot + slider) right after its two parts.
fn event_floats() -> &'static [EventFloat] {
    static F: OnceLock<Vec<EventFloat>> = OnceLock::new();
    F.get_or_init(|| {
        let f = |name, unit, doc, get: fn(&CollisionEvent) -> f64| EventFloat {
            name,
            unit,
            doc,
            source: Source::Field(get),
        };
        let mut cols = vec![
            f("start_time", "s", "time of the first step with overlap", |e| {
                e.start_time
            }),
            f(
                "duration",
                "s",
                "from the first step with overlap to the first without",
                |e| e.duration,
            ),
            f("impact_x", "m", "contact point x at the first step, vial frame", |e| {
                e.impact_x
            }),
            f("impact_y", "m", "contact point y at the first step, vial frame", |e| {
                e.impact_y
            }),
            f(
                "impact_normal_speed",
                "m/s",
                "approach speed v_n at the first step",
                |e| e.impact_normal_speed,
            ),
            f(
                "impact_tangential_speed",
                "m/s",
                "tangential slip speed v_t at the first step",
                |e| e.impact_tangential_speed,
            ),
            f("max_overlap", "m", "largest overlap during the contact", |e| {
                e.max_overlap
            }),
            f(
                "peak_normal_force",
                "N",
                "largest normal force during the contact",
                |e| e.peak_normal_force,
            ),
        ];
        for (k, (name, doc)) in Dissipation::NAMES
            .into_iter()
            .zip(Dissipation::DESCRIPTIONS)
            .enumerate()
        {
            cols.push(EventFloat {
                name,
                unit: Dissipation::UNIT,
                doc,
                source: Source::Channel(k),
            });
            if name == "e_tangential_slider" {
                cols.push(f(
                    "e_tangential",
                    Dissipation::UNIT,
                    "tangential dissipation, dashpot + slider",
                    CollisionEvent::e_tangential,
                ));
            }
        }
        cols
    })
}

/// The schema of event batches.
pub fn event_schema() -> SchemaRef {
    static S: OnceLock<SchemaRef> = OnceLock::new();
    S.get_or_init(|| {
        let mut fields = vec![
            field("kind", DataType::Utf8, false, "-", "\"ball-ball\" or \"ball-wall\""),
            field(
                "ball_i",
                DataType::UInt32,
                false,
                "-",
                "first ball (the lower index for ball-ball)",
            ),
            field("ball_j", DataType::UInt32, true, "-", "second ball; null for the wall"),
        ];
        for c in event_floats() {
            fields.push(field(c.name, DataType::Float64, false, c.unit, c.doc));
        }
        let mut md = HashMap::new();
        md.insert("pmill_rs.table".to_string(), "collision_events".to_string());
        md.insert("pmill_rs.version".to_string(), env!("CARGO_PKG_VERSION").to_string());
        Arc::new(Schema::new_with_metadata(fields, md))
    })
    .clone()
}

/// The collision-event table's columns and their units, `(name, unit)` in schema order,
/// read off the schema itself (the package's `EVENT_COLUMNS` is built from this).
#[pyo3::pyfunction]
pub fn event_columns() -> Vec<(String, String)> {
    event_schema()
        .fields()
        .iter()
        .map(|f| (f.name().clone(), f.metadata().get("unit").cloned().unwrap_or_default()))
        .collect()
}

/// Events as one record batch.
pub fn events_batch(events: &[CollisionEvent]) -> Result<RecordBatch, ArrowError> {
    let n = events.len();
    let mut kind = StringBuilder::with_capacity(n, n * 9);
    let mut bi = UInt32Builder::with_capacity(n);
    let mut bj = UInt32Builder::with_capacity(n);
    for ev in events {
        kind.append_value(ev.kind.name());
        bi.append_value(ev.ball_i);
        if ev.ball_j == WALL {
            bj.append_null();
        } else {
            bj.append_value(ev.ball_j);
        }
    }
    let mut cols: Vec<ArrayRef> = vec![Arc::new(kind.finish()), Arc::new(bi.finish()), Arc::new(bj.finish())];
    for c in event_floats() {
        let mut b = Float64Builder::with_capacity(n);
        match c.source {
            Source::Field(get) => events.iter().for_each(|ev| b.append_value(get(ev))),
            Source::Channel(k) => events
                .iter()
                .for_each(|ev| b.append_value(ev.dissipation.as_array()[k])),
        }
        cols.push(Arc::new(b.finish()));
    }
    RecordBatch::try_new(event_schema(), cols)
}

/// The schema of departure batches.
pub fn departure_schema() -> SchemaRef {
    static S: OnceLock<SchemaRef> = OnceLock::new();
    S.get_or_init(|| {
        let f = |n: &str, u: &str, d: &str| field(n, DataType::Float64, false, u, d);
        let fields = vec![
            field("ball", DataType::UInt32, false, "-", "ball index"),
            f("time", "s", "time the ball lost its last contact"),
            f("x", "m", "departure point x, vial frame"),
            f("y", "m", "departure point y, vial frame"),
            f("vx", "m/s", "velocity x at departure, vial frame"),
            f("vy", "m/s", "velocity y at departure, vial frame"),
            f(
                "angle",
                "rad",
                "polar angle of the departure point about the vial centre, from +x anticlockwise",
            ),
            field(
                "from_wall",
                DataType::Boolean,
                false,
                "-",
                "the last contact lost was with the wall",
            ),
        ];
        let mut md = HashMap::new();
        md.insert("pmill_rs.table".to_string(), "departures".to_string());
        md.insert("pmill_rs.version".to_string(), env!("CARGO_PKG_VERSION").to_string());
        Arc::new(Schema::new_with_metadata(fields, md))
    })
    .clone()
}

/// Departures as one record batch.
pub fn departures_batch(deps: &[Departure]) -> Result<RecordBatch, ArrowError> {
    let n = deps.len();
    let mut ball = UInt32Builder::with_capacity(n);
    let mut fl: Vec<Float64Builder> = (0..6).map(|_| Float64Builder::with_capacity(n)).collect();
    let mut wall = BooleanBuilder::with_capacity(n);
    for d in deps {
        ball.append_value(d.ball);
        for (b, v) in fl.iter_mut().zip([d.time, d.x, d.y, d.vx, d.vy, d.angle]) {
            b.append_value(v);
        }
        wall.append_value(d.from_wall);
    }
    let mut cols: Vec<ArrayRef> = vec![Arc::new(ball.finish())];
    for mut b in fl {
        cols.push(Arc::new(b.finish()));
    }
    cols.push(Arc::new(wall.finish()));
    RecordBatch::try_new(departure_schema(), cols)
}

/// The schema of trajectory batches.
pub fn trajectory_schema() -> SchemaRef {
    static S: OnceLock<SchemaRef> = OnceLock::new();
    S.get_or_init(|| {
        let f = |n: &str, u: &str, d: &str| field(n, DataType::Float64, false, u, d);
        let fields = vec![
            f("time", "s", "sample time"),
            field("ball", DataType::UInt32, false, "-", "ball index"),
            f("x", "m", "position x, vial frame"),
            f("y", "m", "position y, vial frame"),
            f("vx", "m/s", "velocity x relative to the vial frame"),
            f("vy", "m/s", "velocity y relative to the vial frame"),
            f("spin", "rad/s", "spin about +z relative to the vial frame"),
        ];
        let mut md = HashMap::new();
        md.insert("pmill_rs.table".to_string(), "trajectory".to_string());
        md.insert("pmill_rs.version".to_string(), env!("CARGO_PKG_VERSION").to_string());
        Arc::new(Schema::new_with_metadata(fields, md))
    })
    .clone()
}

/// Trajectory samples as one record batch.
pub fn trajectory_batch(samples: &[TrajectorySample]) -> Result<RecordBatch, ArrowError> {
    let n = samples.len();
    let mut time = Float64Builder::with_capacity(n);
    let mut ball = UInt32Builder::with_capacity(n);
    let mut fl: Vec<Float64Builder> = (0..5).map(|_| Float64Builder::with_capacity(n)).collect();
    for s in samples {
        time.append_value(s.time);
        ball.append_value(s.ball);
        for (b, v) in fl.iter_mut().zip([s.x, s.y, s.vx, s.vy, s.spin]) {
            b.append_value(v);
        }
    }
    let mut cols: Vec<ArrayRef> = vec![Arc::new(time.finish()), Arc::new(ball.finish())];
    for mut b in fl {
        cols.push(Arc::new(b.finish()));
    }
    RecordBatch::try_new(trajectory_schema(), cols)
}
