//! MCAP recorder: writes a run as an [MCAP](https://mcap.dev) file that opens directly in
//! Foxglove Studio and PlotJuggler.
//!
//! # Layout
//!
//! Every message is JSON (channel message encoding `json`), and every channel has a schema of
//! encoding `jsonschema` whose data is a JSON Schema document describing exactly the fields of
//! its messages (`"additionalProperties": false`, every field `required`, numbers as
//! `"number"`, counters as `"integer"`, arrays with `"items"`, and `minItems`/`maxItems` where
//! the length is fixed for the whole run). JSON + jsonschema is what both Foxglove Studio and
//! PlotJuggler read without plugins. One schema and one channel per topic:
//!
//! | topic | fields |
//! | --- | --- |
//! | `/tracking` | `t`, `output` \[n\], `reference` \[n\], `error` \[n\], `error_norm` |
//! | `/effort` | `t`, `command` \[m\], `applied` \[m\], `clipped` (bool), `force_error` |
//! | `/failures` | `t`, `failed` \[m\] (bool) |
//! | `/estimates` | `t`, `patterns`: `[{name, healthy, chi, theta, rho, chi_mean}]` |
//! | `/allocation` | `t`, `latency_ns`, `clarabel_solves`, `fallbacks`, `patterns`: `[{name, active: [{actuator, bound}], command}]` |
//! | `/events` | `foxglove.Log`: `timestamp {sec, nsec}`, `level`, `message`, `name`, `file`, `line` |
//!
//! `/events` carries the run's [`RunEvent`]s, one message each, never decimated: the
//! scenario's failures starting and ending (level 3 WARNING / 2 INFO), every solver fallback
//! with its pattern, Clarabel status and iterations (3 WARNING), a divergence (4 ERROR) and an
//! interruption (2 INFO). Its schema is named `foxglove.Log` (encoding `jsonschema`), so
//! Foxglove shows the messages in its Log panel; `name` is the event's kind
//! (`failure_start`, `failure_end`, `solver_fallback`, `diverged`, `interrupted`), `file` the
//! scenario's file name and `line` 0, `timestamp` the simulation time.
//!
//! n is the number of controlled outputs (their names, in order, are in the `/tracking`
//! schema's `description`), m the number of actuators. In `/estimates`, pattern rows follow
//! the pattern's healthy actuators: `healthy` lists them 1-based, `chi` has one entry per
//! healthy row, `theta` is |H| rows of p, `rho` is |H| rows of |F|·basis_len (failed actuator
//! k in the pattern's failed order, basis component b at k·basis_len + b), and `chi_mean` is
//! the mean of `chi` (0 for a pattern without healthy actuators). In `/allocation`, `active`
//! lists the pattern's rows that sit at a bound (`actuator` 1-based, `bound` `"lower"` or
//! `"upper"`) and `command` is the pattern's command on its healthy rows.
//!
//! The file also holds the scenario text as an attachment (`<scenario>.toml`, media type
//! `application/toml`), a metadata record `parameters` (the run's parameters plus
//! `scenario`, `system`, `allocation`, `family`, `sample_period`, `duration`,
//! `record_period`) and a metadata record `patterns` (pattern name → its healthy and failed
//! actuators, 1-based, e.g. `healthy [1, 2]; failed [3]`).
//!
//! # Time base
//!
//! `log_time = publish_time = round(t · 10⁹)`: simulation time in nanoseconds from 0, not
//! wall-clock time. The `t` field of every message carries the same time in seconds. The
//! sequence number counts the messages of each channel from 0.
//!
//! # Decimation, chunks and atomic write
//!
//! As for every file recorder ([`super`]): every N-th control step is written, the final
//! step always, into a temporary file next to the target. [`Recorder::finish`] finishes the
//! MCAP (summary and indexes), checks the writer's error, syncs the file and renames it onto
//! the target.
//!
//! Messages go into zstd-compressed chunks of at most [`CHUNK_SIZE`] bytes (uncompressed),
//! each assembled in memory and written whole (the writer does not seek back into a chunk).
//! So the temporary file of a run killed outright (SIGKILL) is a valid MCAP prefix: a
//! streaming reader reads every chunk before the cut, and loses at most the last chunk and
//! the write buffer — a fraction of a second of a typical run.
//!
//! # No NaN, no Infinity
//!
//! JSON cannot hold non-finite numbers (serde_json would write `null`, which breaks the
//! `"number"` schema). Every step this format writes has passed the value check
//! ([`StepShape::check_finite`](super::StepShape::check_finite)), so a non-finite value anywhere
//! in a written step fails [`Recorder::step`] (or `finish`, for the pending final step) and
//! discards the output. Values are never replaced by sentinels.
//!
//! [`Recorder::step`]: super::Recorder::step
//! [`Recorder::finish`]: super::Recorder::finish

use std::collections::BTreeMap;
use std::path::PathBuf;

use ::mcap::records::{MessageHeader, Metadata};
use ::mcap::{Attachment, WriteOptions, Writer};
use afc_allocation::RowState;
use serde::{Serialize, Serializer};
use serde_json::{json, Value};

use super::file::OutputFile;
use super::session::{Format, Setup};
use super::{chi_mean, FileRecorder, RecordError, RunInfo, RunProblem, StepView};
use crate::control::PatternView;
use crate::events::RunEvent;

/// The topics, in the order their channels are added; the first five get one message per
/// recorded step, `/events` one per [`RunEvent`].
pub const TOPICS: [&str; 6] = ["/tracking", "/effort", "/failures", "/estimates", "/allocation", "/events"];
/// The topics written at every recorded step.
pub const STEP_TOPICS: [&str; 5] = ["/tracking", "/effort", "/failures", "/estimates", "/allocation"];
const TRACKING: usize = 0;
const EFFORT: usize = 1;
const FAILURES: usize = 2;
const ESTIMATES: usize = 3;
const ALLOCATION: usize = 4;
const EVENTS: usize = 5;

/// The chunk size (uncompressed bytes): small enough that a killed run loses little.
pub const CHUNK_SIZE: u64 = 64 * 1024;

/// Records a run as an MCAP file (see the [module docs](self)).
pub type McapRecorder = FileRecorder<McapFormat>;

/// The MCAP format of [`McapRecorder`].
pub struct McapFormat {
    sink: Sink,
    layout: Layout,
    /// pattern names (event messages) and the scenario's file name (their `file`)
    pattern_names: Vec<String>,
    scenario_file: String,
}

/// The MCAP writer and the per-channel state.
struct Sink {
    path: PathBuf,
    writer: Writer<OutputFile>,
    channels: [u16; 6],
    sequence: [u32; 6],
    /// reused message buffer
    buf: Vec<u8>,
}

/// What the messages need of the run's sizes.
struct Layout {
    params: usize,
    basis_len: usize,
    patterns: Vec<PatternLayout>,
}

struct PatternLayout {
    name: String,
    /// 1-based actuator numbers of the healthy rows
    healthy: Vec<u64>,
    failed: usize,
}

impl PatternLayout {
    fn rows(&self) -> usize {
        self.healthy.len()
    }
}

impl Format for McapFormat {
    fn validate(info: &RunInfo, setup: &Setup) -> Result<(), RunProblem> {
        parameters_metadata(info, setup.record_period).map(drop)
    }

    fn begin(file: OutputFile, info: &RunInfo, setup: &Setup) -> Result<Self, RecordError> {
        let path = file.target().to_path_buf();
        let parameters = parameters_metadata(info, setup.record_period).map_err(|problem| RecordError::Run {
            path: path.clone(),
            problem,
        })?;
        let writer = WriteOptions::new()
            .library("afc")
            .profile("")
            .chunk_size(Some(CHUNK_SIZE))
            .disable_seeking(true)
            .create(file)
            .map_err(|source| RecordError::Mcap {
                path: path.clone(),
                source,
            })?;
        let mut sink = Sink {
            path,
            writer,
            channels: [0; 6],
            sequence: [0; 6],
            buf: Vec::with_capacity(4096),
        };
        sink.write_header(info, parameters)?;
        let layout = Layout {
            params: info.params,
            basis_len: info.basis_len,
            patterns: info
                .patterns
                .iter()
                .map(|p| PatternLayout {
                    name: p.name.clone(),
                    healthy: p.healthy.iter().map(|&j| j as u64 + 1).collect(),
                    failed: p.failed.len(),
                })
                .collect(),
        };
        Ok(McapFormat {
            sink,
            layout,
            pattern_names: info.patterns.iter().map(|p| p.name.clone()).collect(),
            scenario_file: format!("{}.toml", info.scenario),
        })
    }

    /// One `foxglove.Log` message on `/events`.
    fn event(&mut self, event: &RunEvent<'_>) -> Result<(), RecordError> {
        let t = event.t();
        let time = log_time(t).ok_or_else(|| RecordError::LogTime {
            path: self.sink.path.clone(),
            t,
        })?;
        let message = LogMsg {
            timestamp: Timestamp {
                sec: time / 1_000_000_000,
                nsec: (time % 1_000_000_000) as u32,
            },
            level: event.level() as u8,
            message: event.message(&self.pattern_names),
            name: event.kind(),
            file: &self.scenario_file,
            line: 0,
        };
        self.sink.put(EVENTS, time, &message)
    }

    /// Writes one message per topic.
    fn write(&mut self, view: &StepView<'_>) -> Result<(), RecordError> {
        let sink = &mut self.sink;
        let t = view.t;
        let time = log_time(t).ok_or_else(|| RecordError::LogTime {
            path: sink.path.clone(),
            t,
        })?;
        let tracking = TrackingMsg {
            t,
            output: view.output,
            reference: view.reference,
            error: view.error,
            error_norm: view.error_norm,
        };
        sink.put(TRACKING, time, &tracking)?;
        let effort = EffortMsg {
            t,
            command: view.command,
            applied: view.applied,
            clipped: view.clipped,
            force_error: view.force_error,
        };
        sink.put(EFFORT, time, &effort)?;
        sink.put(FAILURES, time, &FailuresMsg { t, failed: view.failed })?;
        let estimates = EstimatesMsg {
            t,
            patterns: EstimatePatterns {
                layout: &self.layout,
                views: view.patterns,
            },
        };
        sink.put(ESTIMATES, time, &estimates)?;
        let allocation = AllocationMsg {
            t,
            latency_ns: view.stats.allocation_ns,
            clarabel_solves: view.stats.clarabel_solves,
            fallbacks: view.stats.fallbacks,
            patterns: AllocationPatterns {
                layout: &self.layout.patterns,
                views: view.patterns,
            },
        };
        sink.put(ALLOCATION, time, &allocation)
    }

    fn finish(self) -> Result<OutputFile, RecordError> {
        let Sink { path, mut writer, .. } = self.sink;
        let finished = writer.finish();
        let file = writer.into_inner();
        finished.map_err(|source| RecordError::Mcap { path, source })?;
        Ok(file)
    }
}

fn fmt_actuators(indices: &[usize]) -> String {
    let numbers: Vec<String> = indices.iter().map(|j| (j + 1).to_string()).collect();
    format!("[{}]", numbers.join(", "))
}

/// The `parameters` metadata: the run's own parameters plus the fixed keys. A parameter
/// that repeats a fixed key with a different value is an error.
fn parameters_metadata(info: &RunInfo, record_period: f64) -> Result<BTreeMap<String, String>, RunProblem> {
    let mut map = BTreeMap::new();
    let fixed = [
        ("scenario", info.scenario.clone()),
        ("system", info.system.clone()),
        ("allocation", info.allocation.to_string()),
        ("family", info.family.clone()),
        ("sample_period", info.sample_period.to_string()),
        ("duration", info.duration.to_string()),
        ("record_period", record_period.to_string()),
    ];
    for (k, v) in fixed {
        map.insert(k.to_string(), v);
    }
    for (k, v) in &info.parameters {
        match map.get(k) {
            Some(old) if old != v => {
                return Err(RunProblem::ParameterConflict {
                    key: k.clone(),
                    first: old.clone(),
                    second: v.clone(),
                })
            }
            Some(_) => {}
            None => {
                map.insert(k.clone(), v.clone());
            }
        }
    }
    Ok(map)
}

impl Sink {
    fn mcap_error(&self, source: ::mcap::McapError) -> RecordError {
        RecordError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// Schemas, channels, the scenario attachment and the metadata records.
    fn write_header(&mut self, info: &RunInfo, parameters: BTreeMap<String, String>) -> Result<(), RecordError> {
        for (i, (name, schema)) in schemas(info).iter().enumerate() {
            let data = serde_json::to_vec_pretty(schema).map_err(|source| RecordError::Json {
                path: self.path.clone(),
                what: format!("schema {name}"),
                source,
            })?;
            let schema_id = self.writer.add_schema(name, "jsonschema", &data).map_err(|e| self.mcap_error(e))?;
            self.channels[i] = self
                .writer
                .add_channel(schema_id, TOPICS[i], "json", &BTreeMap::new())
                .map_err(|e| self.mcap_error(e))?;
        }
        let attachment = Attachment {
            log_time: 0,
            create_time: 0,
            name: format!("{}.toml", info.scenario),
            media_type: "application/toml".to_string(),
            data: info.scenario_text.as_bytes().into(),
        };
        self.writer.attach(&attachment).map_err(|e| self.mcap_error(e))?;
        let parameters = Metadata {
            name: "parameters".to_string(),
            metadata: parameters,
        };
        self.writer.write_metadata(&parameters).map_err(|e| self.mcap_error(e))?;
        let patterns = Metadata {
            name: "patterns".to_string(),
            metadata: info
                .patterns
                .iter()
                .map(|p| {
                    let text = format!("healthy {}; failed {}", fmt_actuators(&p.healthy), fmt_actuators(&p.failed));
                    (p.name.clone(), text)
                })
                .collect(),
        };
        self.writer.write_metadata(&patterns).map_err(|e| self.mcap_error(e))
    }

    fn put<M: Serialize>(&mut self, topic: usize, time: u64, message: &M) -> Result<(), RecordError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, message).map_err(|source| RecordError::Json {
            path: self.path.clone(),
            what: TOPICS[topic].to_string(),
            source,
        })?;
        let header = MessageHeader {
            channel_id: self.channels[topic],
            sequence: self.sequence[topic],
            log_time: time,
            publish_time: time,
        };
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            })?;
        self.sequence[topic] = self.sequence[topic].wrapping_add(1);
        Ok(())
    }
}

/// `round(t · 10⁹)` as nanoseconds, if it fits.
fn log_time(t: f64) -> Option<u64> {
    let ns = (t * 1e9).round();
    // 2^64 is exactly representable; anything at or above it does not fit
    (0.0..18_446_744_073_709_551_616.0).contains(&ns).then_some(ns as u64)
}

// ---------------------------------------------------------------------------------------
// messages

#[derive(Serialize)]
struct Timestamp {
    sec: u64,
    nsec: u32,
}

/// `foxglove.Log`
#[derive(Serialize)]
struct LogMsg<'a> {
    timestamp: Timestamp,
    level: u8,
    message: String,
    name: &'a str,
    file: &'a str,
    line: u32,
}

#[derive(Serialize)]
struct TrackingMsg<'a> {
    t: f64,
    output: &'a [f64],
    reference: &'a [f64],
    error: &'a [f64],
    error_norm: f64,
}

#[derive(Serialize)]
struct EffortMsg<'a> {
    t: f64,
    command: &'a [f64],
    applied: &'a [f64],
    clipped: bool,
    force_error: f64,
}

#[derive(Serialize)]
struct FailuresMsg<'a> {
    t: f64,
    failed: &'a [bool],
}

#[derive(Serialize)]
struct EstimatesMsg<'a> {
    t: f64,
    patterns: EstimatePatterns<'a>,
}

struct EstimatePatterns<'a> {
    layout: &'a Layout,
    views: &'a [PatternView<'a>],
}

#[derive(Serialize)]
struct EstimatePattern<'a> {
    name: &'a str,
    healthy: &'a [u64],
    chi: &'a [f64],
    theta: Rows<'a>,
    rho: Rows<'a>,
    chi_mean: f64,
}

impl Serialize for EstimatePatterns<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let l = self.layout;
        s.collect_seq(l.patterns.iter().zip(self.views).map(|(pl, pv)| {
            let rows = pl.rows();
            EstimatePattern {
                name: &pl.name,
                healthy: &pl.healthy,
                chi: pv.chi,
                theta: Rows {
                    data: pv.theta,
                    rows,
                    width: l.params,
                },
                rho: Rows {
                    data: pv.rho,
                    rows,
                    width: pl.failed * l.basis_len,
                },
                chi_mean: chi_mean(pv.chi),
            }
        }))
    }
}

/// A row-major matrix as an array of rows (works for zero-width rows too).
struct Rows<'a> {
    data: &'a [f64],
    rows: usize,
    width: usize,
}

impl Serialize for Rows<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let w = self.width;
        s.collect_seq((0..self.rows).map(|r| &self.data[r * w..(r + 1) * w]))
    }
}

#[derive(Serialize)]
struct AllocationMsg<'a> {
    t: f64,
    latency_ns: u64,
    clarabel_solves: u32,
    fallbacks: u32,
    patterns: AllocationPatterns<'a>,
}

struct AllocationPatterns<'a> {
    layout: &'a [PatternLayout],
    views: &'a [PatternView<'a>],
}

#[derive(Serialize)]
struct AllocationPattern<'a> {
    name: &'a str,
    active: ActiveRows<'a>,
    command: &'a [f64],
}

impl Serialize for AllocationPatterns<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.layout.iter().zip(self.views).map(|(pl, pv)| AllocationPattern {
            name: &pl.name,
            active: ActiveRows {
                healthy: &pl.healthy,
                rows: pv.rows,
            },
            command: pv.command,
        }))
    }
}

struct ActiveRows<'a> {
    healthy: &'a [u64],
    rows: &'a [RowState],
}

#[derive(Serialize)]
struct ActiveRow {
    actuator: u64,
    bound: &'static str,
}

impl Serialize for ActiveRows<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.healthy.iter().zip(self.rows).filter_map(|(&actuator, row)| match row {
            RowState::Free => None,
            RowState::AtLower => Some(ActiveRow { actuator, bound: "lower" }),
            RowState::AtUpper => Some(ActiveRow { actuator, bound: "upper" }),
        }))
    }
}

// ---------------------------------------------------------------------------------------
// schemas

const SCHEMA_DIALECT: &str = "https://json-schema.org/draft/2020-12/schema";

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn integer(description: &str) -> Value {
    json!({ "type": "integer", "description": description })
}

fn array(items: Value, len: Option<usize>, description: &str) -> Value {
    let mut a = json!({ "type": "array", "items": items, "description": description });
    if let Some(n) = len {
        a["minItems"] = json!(n);
        a["maxItems"] = json!(n);
    }
    a
}

/// A closed object: every property required, no others allowed.
fn object(description: &str, properties: Vec<(&str, Value)>) -> Value {
    let required: Vec<&str> = properties.iter().map(|(k, _)| *k).collect();
    let properties: serde_json::Map<String, Value> = properties.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
    json!({
        "type": "object",
        "description": description,
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

/// A top-level schema document.
fn document(title: &str, mut body: Value) -> Value {
    body["$schema"] = json!(SCHEMA_DIALECT);
    body["title"] = json!(title);
    body
}

/// The `foxglove.Log` schema (the fields of Foxglove's own, in the recorder's JSON Schema
/// subset: the level as an integer enum instead of `oneOf` constants).
fn log_schema() -> Value {
    let log = object(
        "A log message (foxglove.Log): an event of the run",
        vec![
            (
                "timestamp",
                object(
                    "simulation time of the event",
                    vec![("sec", integer("whole seconds")), ("nsec", integer("nanoseconds, 0 to 999999999"))],
                ),
            ),
            (
                "level",
                json!({ "type": "integer", "enum": [0, 1, 2, 3, 4, 5],
                        "description": "foxglove.LogLevel: 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL" }),
            ),
            ("message", json!({ "type": "string", "description": "what happened" })),
            (
                "name",
                json!({ "type": "string", "description": "the event's kind: failure_start, failure_end, solver_fallback, diverged, interrupted" }),
            ),
            ("file", json!({ "type": "string", "description": "the scenario file" })),
            ("line", integer("line in the file (0: the run as a whole)")),
        ],
    );
    document("foxglove.Log", log)
}

/// (schema name, schema document) per topic, in [`TOPICS`] order.
fn schemas(info: &RunInfo) -> [(&'static str, Value); 6] {
    let n = info.output_names.len();
    let m = info.actuators;
    let names = info.output_names.join(", ");
    let time = || number("simulation time, s from the start of the run");
    let outputs = |what: &str| array(number(""), Some(n), &format!("{what}, in order: {names}"));
    let per_actuator = |items: Value, what: &str| array(items, Some(m), &format!("{what}, one per actuator (actuator j at index j − 1)"));
    let tracking = object(
        &format!(
            "Output tracking at a control step. output, reference and error have one \
             component per controlled output, in order: {names}"
        ),
        vec![
            ("t", time()),
            ("output", outputs("plant outputs y")),
            ("reference", outputs("reference y_r")),
            ("error", outputs("tracking error y − y_r")),
            ("error_norm", number("‖y − y_r‖₂")),
        ],
    );
    let effort = object(
        "Actuator effort at a control step",
        vec![
            ("t", time()),
            ("command", per_actuator(number(""), "the bank's total command τ_c")),
            (
                "applied",
                per_actuator(
                    number(""),
                    "what reached the plant: saturated command on healthy actuators, \
                     failure value on failed ones",
                ),
            ),
            (
                "clipped",
                json!({ "type": "boolean", "description": "the plant clipped a healthy actuator's command" }),
            ),
            ("force_error", number("‖B (τ_applied − τ_command)‖ over healthy actuators")),
        ],
    );
    let failures = object(
        "Actuator failure indicators at a control step",
        vec![
            ("t", time()),
            ("failed", per_actuator(json!({ "type": "boolean" }), "σ_j: actuator j has failed")),
        ],
    );
    let row = |what: &str| array(number(""), None, what);
    let estimates = object(
        "Adaptive estimates of each compensator at a control step; rows follow the \
         pattern's healthy actuators",
        vec![
            ("t", time()),
            (
                "patterns",
                array(
                    object(
                        "one failure pattern's compensator",
                        vec![
                            ("name", json!({ "type": "string", "description": "pattern name" })),
                            (
                                "healthy",
                                array(integer(""), None, "the pattern's healthy actuators, 1-based, one per row"),
                            ),
                            ("chi", array(number(""), None, "χ_ij, one per healthy row")),
                            (
                                "theta",
                                array(
                                    row(&format!("θ_ij ({} parameters)", info.params)),
                                    None,
                                    "θ_ij, one row per healthy actuator",
                                ),
                            ),
                            (
                                "rho",
                                array(
                                    row(&format!(
                                        "ρ_ik(j): failed actuator k (in the pattern's failed \
                                         order), basis component b at k·{} + b",
                                        info.basis_len
                                    )),
                                    None,
                                    "ρ_ik(j), one row per healthy actuator",
                                ),
                            ),
                            ("chi_mean", number("mean of chi (0 without healthy rows)")),
                        ],
                    ),
                    Some(info.patterns.len()),
                    "one entry per failure pattern, in the bank's order",
                ),
            ),
        ],
    );
    let allocation = object(
        "Control allocation at a control step",
        vec![
            ("t", time()),
            (
                "latency_ns",
                integer("wall-clock ns spent in allocation at this step (all compensators)"),
            ),
            ("clarabel_solves", integer("QP solves at this step that needed Clarabel")),
            ("fallbacks", integer("QP solves at this step that fell back")),
            (
                "patterns",
                array(
                    object(
                        "one failure pattern's allocation",
                        vec![
                            ("name", json!({ "type": "string", "description": "pattern name" })),
                            (
                                "active",
                                array(
                                    object(
                                        "a row at a bound",
                                        vec![
                                            ("actuator", integer("actuator number, 1-based")),
                                            ("bound", json!({ "type": "string", "enum": ["lower", "upper"] })),
                                        ],
                                    ),
                                    None,
                                    "the rows at a bound (the active set)",
                                ),
                            ),
                            ("command", array(number(""), None, "the compensator's command on its healthy rows")),
                        ],
                    ),
                    Some(info.patterns.len()),
                    "one entry per failure pattern, in the bank's order",
                ),
            ),
        ],
    );
    [
        ("afc.Tracking", document("afc.Tracking", tracking)),
        ("afc.Effort", document("afc.Effort", effort)),
        ("afc.Failures", document("afc.Failures", failures)),
        ("afc.Estimates", document("afc.Estimates", estimates)),
        ("afc.Allocation", document("afc.Allocation", allocation)),
        ("foxglove.Log", log_schema()),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::fixtures::{expected_steps, info, record, Fake, TestDir, TS};
    use crate::record::Recorder;
    use std::collections::HashMap;
    use std::fs;
    use std::path::Path;

    /// Records steps 0..=last of the fixture run and finishes.
    fn record_to(path: &Path, record_period: f64, last: u64) {
        record(&mut McapRecorder::new(path, record_period), &info(), last, |_| {});
    }

    struct Read {
        summary: ::mcap::Summary,
        /// topic → (schema encoding, schema document, message encoding)
        channels: HashMap<String, (String, Value, String)>,
        /// topic → [(sequence, log_time, publish_time, message)]
        messages: HashMap<String, Vec<(u32, u64, u64, Value)>>,
        bytes: Vec<u8>,
    }

    fn read(path: &Path) -> Read {
        let bytes = fs::read(path).unwrap();
        let summary = ::mcap::Summary::read(&bytes).unwrap().expect("a summary section");
        let mut channels = HashMap::new();
        for ch in summary.channels.values() {
            let schema = ch.schema.as_ref().expect("every channel has a schema");
            let doc: Value = serde_json::from_slice(&schema.data).expect("schema is JSON");
            channels.insert(ch.topic.clone(), (schema.encoding.clone(), doc, ch.message_encoding.clone()));
        }
        let mut messages: HashMap<String, Vec<_>> = HashMap::new();
        for m in ::mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let v: Value = serde_json::from_slice(&m.data).expect("message is JSON");
            messages
                .entry(m.channel.topic.clone())
                .or_default()
                .push((m.sequence, m.log_time, m.publish_time, v));
        }
        Read {
            summary,
            channels,
            messages,
            bytes,
        }
    }

    fn has_null(v: &Value) -> bool {
        match v {
            Value::Null => true,
            Value::Array(a) => a.iter().any(has_null),
            Value::Object(o) => o.values().any(has_null),
            _ => false,
        }
    }

    /// A validator for the subset of JSON Schema the recorder emits. Keywords outside the
    /// subset are rejected, so the schema cannot say something this check ignores.
    fn validate(schema: &Value, v: &Value, at: &str) -> Result<(), String> {
        let s = schema.as_object().ok_or_else(|| format!("{at}: schema is not an object"))?;
        for key in s.keys() {
            let known = [
                "$schema",
                "title",
                "description",
                "type",
                "properties",
                "required",
                "additionalProperties",
                "items",
                "minItems",
                "maxItems",
                "enum",
            ];
            if !known.contains(&key.as_str()) {
                return Err(format!("{at}: unsupported schema keyword `{key}`"));
            }
        }
        let ty = s
            .get("type")
            .and_then(Value::as_str)
            .ok_or_else(|| format!("{at}: schema without a type"))?;
        let ok = match ty {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "number" => v.is_number(),
            "integer" => v.is_u64() || v.is_i64(),
            "boolean" => v.is_boolean(),
            "string" => v.is_string(),
            other => return Err(format!("{at}: unsupported type `{other}`")),
        };
        if !ok {
            return Err(format!("{at}: expected {ty}, got {v}"));
        }
        if let Some(values) = s.get("enum") {
            let values = values.as_array().ok_or(format!("{at}: enum is not an array"))?;
            if !values.contains(v) {
                return Err(format!("{at}: {v} is not one of {values:?}"));
            }
        }
        if let Some(o) = v.as_object() {
            let empty = serde_json::Map::new();
            let props = match s.get("properties") {
                Some(p) => p.as_object().ok_or(format!("{at}: properties not an object"))?,
                None => &empty,
            };
            if let Some(req) = s.get("required") {
                for r in req.as_array().ok_or(format!("{at}: required not an array"))? {
                    let r = r.as_str().ok_or(format!("{at}: required entry not a string"))?;
                    if !o.contains_key(r) {
                        return Err(format!("{at}: missing required field `{r}`"));
                    }
                }
            }
            match s.get("additionalProperties") {
                None => {}
                Some(Value::Bool(false)) => {
                    if let Some(k) = o.keys().find(|k| !props.contains_key(*k)) {
                        return Err(format!("{at}: field `{k}` is not in the schema"));
                    }
                }
                Some(other) => return Err(format!("{at}: unsupported additionalProperties {other}")),
            }
            for (k, sub) in props {
                if let Some(x) = o.get(k) {
                    validate(sub, x, &format!("{at}.{k}"))?;
                }
            }
        }
        if let Some(a) = v.as_array() {
            let len = a.len() as u64;
            if let Some(min) = s.get("minItems").and_then(Value::as_u64) {
                if len < min {
                    return Err(format!("{at}: {len} items, fewer than {min}"));
                }
            }
            if let Some(max) = s.get("maxItems").and_then(Value::as_u64) {
                if len > max {
                    return Err(format!("{at}: {len} items, more than {max}"));
                }
            }
            if let Some(items) = s.get("items") {
                for (i, x) in a.iter().enumerate() {
                    validate(items, x, &format!("{at}[{i}]"))?;
                }
            }
        }
        Ok(())
    }

    #[test]
    fn round_trip_reads_back_with_mcap_crate() {
        let dir = TestDir::new();
        let path = dir.join("sub").join("run.mcap");
        record_to(&path, 0.03, 100);
        assert_eq!(dir.entries(), vec!["sub".to_string()]);
        let r = read(&path);

        let expected = expected_steps(100, 3);
        assert_eq!(expected.len(), 35);
        assert_eq!(*expected.last().unwrap(), 100);
        assert_eq!(r.channels.len(), TOPICS.len());
        assert!(r.channels.contains_key("/events") && !r.messages.contains_key("/events"));
        for topic in STEP_TOPICS {
            let (schema_encoding, _, message_encoding) = &r.channels[topic];
            assert_eq!(schema_encoding, "jsonschema", "{topic}");
            assert_eq!(message_encoding, "json", "{topic}");
            let msgs = &r.messages[topic];
            assert_eq!(msgs.len(), expected.len(), "{topic}");
            for (i, ((seq, log_time, publish_time, m), &step)) in msgs.iter().zip(&expected).enumerate() {
                assert_eq!(*seq as usize, i, "{topic}");
                assert_eq!(log_time, publish_time, "{topic}");
                assert!(!has_null(m), "{topic}: null in {m}");
                let t = m["t"].as_f64().expect("t is a number");
                assert_eq!((t * 1e9).round() as u64, *log_time, "{topic}");
                assert_eq!(*log_time, (step as f64 * TS * 1e9).round() as u64, "{topic}");
            }
        }
        let stats = r.summary.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, 5 * expected.len() as u64);
        assert_eq!(stats.message_start_time, 0);
        assert_eq!(stats.message_end_time, 1_000_000_000);

        assert_eq!(r.summary.attachment_indexes.len(), 1);
        let a = ::mcap::read::attachment(&r.bytes, &r.summary.attachment_indexes[0]).unwrap();
        assert_eq!(a.name, "demo.toml");
        assert_eq!(a.media_type, "application/toml");
        assert_eq!((a.log_time, a.create_time), (0, 0));
        assert_eq!(&*a.data, info().scenario_text.as_bytes());

        let mut metadata = HashMap::new();
        for idx in &r.summary.metadata_indexes {
            let m = ::mcap::read::metadata(&r.bytes, idx).unwrap();
            metadata.insert(m.name.clone(), m.metadata);
        }
        assert_eq!(metadata.len(), 2);
        let params = &metadata["parameters"];
        for (k, v) in [
            ("scenario", "demo"),
            ("system", "platform"),
            ("allocation", "qp"),
            ("family", "slotine_li"),
            ("sample_period", "0.01"),
            ("duration", "1"),
            ("record_period", "0.03"),
            ("gain.k", "2.5"),
        ] {
            assert_eq!(params.get(k).map(String::as_str), Some(v), "parameter {k}");
        }
        let patterns = &metadata["patterns"];
        assert_eq!(patterns.len(), 2);
        assert_eq!(patterns["nominal"], "healthy [1, 2, 3]; failed []");
        assert_eq!(patterns["a3_failed"], "healthy [1, 2]; failed [3]");
    }

    #[test]
    fn messages_match_their_schemas_and_content() {
        let dir = TestDir::new();
        let path = dir.join("run.mcap");
        record_to(&path, 0.05, 60);
        let r = read(&path);
        for topic in STEP_TOPICS {
            let (_, schema, _) = &r.channels[topic];
            for (_, _, _, m) in &r.messages[topic] {
                validate(schema, m, topic).unwrap_or_else(|e| panic!("{e}\nmessage: {m}"));
            }
        }
        let desc = r.channels["/tracking"].1["description"].as_str().unwrap();
        assert!(desc.contains("h, theta"), "{desc}");

        // spot-check the content of the forced final step (60 is not on the 5-step grid)
        let info = info();
        let fake = Fake::new(60, &info);
        let last = |topic: &str| r.messages[topic].last().unwrap().3.clone();
        let tr = last("/tracking");
        assert_eq!(tr["output"], json!(fake.output));
        assert_eq!(tr["error"], json!(fake.error));
        let ef = last("/effort");
        assert_eq!(ef["command"], json!(fake.command));
        assert_eq!(ef["applied"], json!(fake.applied));
        assert_eq!(ef["clipped"], json!(false));
        assert_eq!(last("/failures")["failed"], json!([false, false, true]));
        let es = last("/estimates");
        let p1 = &es["patterns"][1];
        assert_eq!(p1["name"], "a3_failed");
        assert_eq!(p1["healthy"], json!([1, 2]));
        assert_eq!(p1["chi"], json!(fake.patterns[1].chi));
        let th = &fake.patterns[1].theta;
        assert_eq!(p1["theta"], json!([[th[0], th[1]], [th[2], th[3]]]));
        let rho = &fake.patterns[1].rho;
        assert_eq!(p1["rho"], json!([[rho[0], rho[1]], [rho[2], rho[3]]]));
        assert_eq!(p1["chi_mean"], json!(chi_mean(&fake.patterns[1].chi)));
        assert_eq!(es["patterns"][0]["rho"], json!([[], [], []]));
        let al = last("/allocation");
        assert_eq!(al["latency_ns"], json!(1060));
        assert_eq!(al["clarabel_solves"], json!(0));
        // step 60: pattern 0 rows (60 + r) % 3 → Free, AtLower, AtUpper
        assert_eq!(
            al["patterns"][0]["active"],
            json!([{"actuator": 2, "bound": "lower"}, {"actuator": 3, "bound": "upper"}])
        );
        // pattern 1 rows (61 + r) % 3 → AtLower, AtUpper
        assert_eq!(
            al["patterns"][1]["active"],
            json!([{"actuator": 1, "bound": "lower"}, {"actuator": 2, "bound": "upper"}])
        );
        assert_eq!(al["patterns"][1]["command"], json!(fake.patterns[1].command));
    }

    #[test]
    fn events_are_foxglove_log_messages() {
        use crate::control::FallbackRecord;
        use crate::divergence::{Divergence, Quantity};
        let dir = TestDir::new();
        let path = dir.join("run.mcap");
        let info = info();
        let mut rec = McapRecorder::new(&path, 0.05);
        rec.begin(&info).unwrap();
        let divergence = Divergence {
            t: 0.12,
            quantity: Quantity::OutputError,
            value: f64::NAN,
            bound: 10.0,
        };
        let events = [
            RunEvent::FailureStart {
                t: 0.04,
                unit: 2,
                actuators: &[2],
            },
            RunEvent::Fallback {
                t: 1.5,
                record: FallbackRecord {
                    pattern: 1,
                    status: Some(afc_allocation::ClarabelStatus::MaxIterations),
                    iterations: 2,
                },
            },
            RunEvent::FallbacksNotListed { t: 1.5, count: 3 },
            RunEvent::Diverged { divergence: &divergence },
            RunEvent::Interrupted { t: 2.0 },
        ];
        for (k, e) in events.iter().enumerate() {
            Fake::new(k as u64, &info).with_view(|v| rec.step(v)).unwrap();
            rec.event(e).unwrap();
        }
        rec.finish().unwrap();
        let r = read(&path);
        let (encoding, schema, message_encoding) = &r.channels["/events"];
        assert_eq!((encoding.as_str(), message_encoding.as_str()), ("jsonschema", "json"));
        assert_eq!(schema["title"], "foxglove.Log");
        let schema_name = r.summary.channels.values().find(|c| c.topic == "/events").unwrap();
        assert_eq!(schema_name.schema.as_ref().unwrap().name, "foxglove.Log");
        let msgs = &r.messages["/events"];
        assert_eq!(msgs.len(), events.len());
        for ((seq, log_time, _, m), (i, e)) in msgs.iter().zip(events.iter().enumerate()) {
            validate(schema, m, "/events").unwrap_or_else(|err| panic!("{err}\nmessage: {m}"));
            assert!(!has_null(m), "{m}");
            assert_eq!(*seq as usize, i);
            assert_eq!(*log_time, (e.t() * 1e9).round() as u64);
            let ts = &m["timestamp"];
            assert_eq!(
                ts["sec"].as_u64().unwrap() * 1_000_000_000 + ts["nsec"].as_u64().unwrap(),
                *log_time
            );
            assert_eq!(m["level"], json!(e.level() as u8));
            assert_eq!(m["name"], json!(e.kind()));
            assert_eq!(m["file"], "demo.toml");
        }
        let text = |i: usize| msgs[i].3["message"].as_str().unwrap().to_string();
        assert!(text(0).contains("unit 3 (u3) failed"), "{}", text(0));
        assert!(
            text(1).contains("pattern a3_failed") && text(1).contains("MaxIterations") && text(1).contains("2 iterations"),
            "{}",
            text(1)
        );
        assert!(text(3).contains("not finite (NaN)"), "{}", text(3));
        assert_eq!(msgs[3].3["level"], json!(4));
        assert_eq!(msgs[1].3["level"], json!(3));
    }

    #[test]
    fn validator_rejects_mismatches() {
        let schemas = schemas(&info());
        let tracking = &schemas[TRACKING].1;
        let good = json!({"t": 0.0, "output": [1.0, 2.0], "reference": [0.0, 0.0],
                          "error": [1.0, 2.0], "error_norm": 2.2});
        validate(tracking, &good, "ok").unwrap();
        let mut extra = good.clone();
        extra["extra"] = json!(1);
        let mut missing = good.clone();
        missing.as_object_mut().unwrap().remove("error_norm");
        let mut null = good.clone();
        null["error_norm"] = Value::Null;
        let mut short = good.clone();
        short["output"] = json!([1.0]);
        let mut text = good.clone();
        text["output"][0] = json!("1");
        for bad in [extra, missing, null, short, text] {
            assert!(validate(tracking, &bad, "bad").is_err(), "accepted {bad}");
        }
        let allocation = &schemas[ALLOCATION].1;
        let mut a = json!({"t": 0.0, "latency_ns": 5, "clarabel_solves": 0, "fallbacks": 0,
            "patterns": [
                {"name": "n", "active": [{"actuator": 1, "bound": "lower"}], "command": [0.0]},
                {"name": "f", "active": [], "command": []}]});
        validate(allocation, &a, "ok").unwrap();
        a["latency_ns"] = json!(5.5);
        assert!(validate(allocation, &a, "bad").is_err());
        a["latency_ns"] = json!(5);
        a["patterns"][0]["active"][0]["bound"] = json!("middle");
        assert!(validate(allocation, &a, "bad").is_err());
    }

    #[test]
    fn a_time_that_cannot_be_a_log_time_fails() {
        let dir = TestDir::new();
        let path = dir.join("run.mcap");
        let info = info();
        let mut rec = McapRecorder::new(&path, 0.0);
        rec.begin(&info).unwrap();
        let mut bad = Fake::new(0, &info);
        bad.t = -1.0;
        let err = bad.with_view(|v| rec.step(v)).unwrap_err();
        assert!(matches!(err, RecordError::LogTime { t: -1.0, .. }), "{err}");
        assert!(err.to_string().contains("t = -1 s cannot be an MCAP log time"), "{err}");
        assert!(dir.entries().is_empty(), "left {:?}", dir.entries());
    }

    #[test]
    fn conflicting_parameter_fails_begin() {
        let dir = TestDir::new();
        let path = dir.join("run.mcap");
        let mut info = info();
        info.parameters.push(("system".into(), "other".into()));
        let mut rec = McapRecorder::new(&path, 0.0);
        let err = rec.begin(&info).unwrap_err();
        assert!(
            matches!(&err, RecordError::Run { problem: RunProblem::ParameterConflict { key, .. }, .. } if key == "system"),
            "{err}"
        );
        assert!(err.to_string().contains("`platform` and `other`"), "{err}");
        assert!(dir.entries().is_empty(), "left {:?}", dir.entries());
    }
}
