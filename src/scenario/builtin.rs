//! The scenarios shipped with afc: every `scenarios/*.toml`, compiled into the binary (by
//! `build.rs`) so `afc list`, `afc run NAME` and the no-argument default work from any
//! directory.

use super::{load, parse, Scenario, ScenarioError};
use std::path::Path;

/// (file stem, text), sorted by name.
pub const SCENARIOS: &[(&str, &str)] = include!(concat!(env!("OUT_DIR"), "/builtin_scenarios.rs"));

/// What `afc` with no arguments compares: a limit-aware scenario.
pub const DEFAULT_SCENARIO: &str = "ch6_lock_in_place_limited";

/// The text of the built-in scenario `name` (its file stem).
pub fn find(name: &str) -> Option<&'static str> {
    SCENARIOS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The built-in scenario `name`, parsed and validated (its path reads `scenarios/NAME.toml`).
pub fn scenario(name: &str) -> Result<Scenario, ScenarioError> {
    let path = format!("scenarios/{name}.toml");
    match find(name) {
        Some(text) => parse(name, &path, text),
        None => Err(ScenarioError {
            file: path,
            line: 0,
            column: 0,
            field: String::new(),
            message: format!("no built-in scenario `{name}` (see `afc list`)"),
        }),
    }
}

/// A scenario named on the command line: a path to a `.toml` file, or the name of a built-in
/// scenario (also written `NAME.toml` or `scenarios/NAME.toml`, as long as no such file exists).
pub fn open(arg: &str) -> Result<Scenario, ScenarioError> {
    let path = Path::new(arg);
    if path.exists() {
        return load(path);
    }
    let stem = arg.strip_suffix(".toml").unwrap_or(arg);
    let stem = Path::new(stem)
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    match find(&stem) {
        Some(text) if !arg.contains('/') || arg.starts_with("scenarios/") => parse(&stem, &format!("scenarios/{stem}.toml"), text),
        _ => Err(ScenarioError {
            file: arg.to_string(),
            line: 0,
            column: 0,
            field: String::new(),
            message: "no such file, and no built-in scenario of that name (see `afc list`)".into(),
        }),
    }
}
