//! The corpus of malformed scenarios (`tests/malformed/NAME.toml`), each with the error it must
//! produce (`NAME.expect`: an optional `at: LINE:COL` and `contains:` lines): wrong types,
//! missing tables and keys, impossible and inconsistent values, bad divergence bounds and
//! solver settings, TOML syntax, garbage bytes, invalid UTF-8, deep nesting. Each must give
//! exactly one error line naming the file (and the position), exit code 2, no panic, and no
//! output file.

use crate::cli::{assert_no_panic, text, TempDir, MANIFEST_DIR};
use std::path::{Path, PathBuf};
use std::process::Command;

struct Expect {
    at: Option<String>,
    contains: Vec<String>,
}

fn expectation(path: &Path) -> Expect {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut at = None;
    let mut contains = Vec::new();
    for line in text.lines() {
        if let Some(v) = line.strip_prefix("at: ") {
            at = Some(v.to_string());
        } else if let Some(v) = line.strip_prefix("contains: ") {
            contains.push(v.to_string());
        } else if !line.trim().is_empty() {
            panic!("{}: unknown line `{line}`", path.display());
        }
    }
    assert!(!contains.is_empty(), "{}: nothing expected", path.display());
    Expect { at, contains }
}

#[test]
fn every_malformed_scenario_gives_one_located_error_exit_2_and_no_file() {
    let corpus = Path::new(MANIFEST_DIR).join("tests/malformed");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&corpus)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 30, "the corpus has {} files", files.len());
    let dir = TempDir::new("malformed_corpus");
    for file in &files {
        let name = file.file_stem().unwrap().to_string_lossy().into_owned();
        let want = expectation(&file.with_extension("expect"));
        let out = dir.path(&name);
        let o = Command::new(env!("CARGO_BIN_EXE_afc"))
            .args(["run", file.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .env_remove("RUST_BACKTRACE")
            .output()
            .unwrap();
        let stderr = text(&o.stderr);
        assert_no_panic(&stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: exit code; stderr:\n{stderr}");
        assert!(
            stderr.ends_with('\n') && stderr.lines().count() == 1,
            "{name}: one error line:\n{stderr}"
        );
        let prefix = match &want.at {
            Some(at) => format!("error: {}:{at}: ", file.display()),
            None => format!("error: {}: ", file.display()),
        };
        assert!(stderr.starts_with(&prefix), "{name}: expected\n  {prefix}\ngot\n  {stderr}");
        for needle in &want.contains {
            assert!(stderr.contains(needle.as_str()), "{name}: `{needle}` not in\n  {stderr}");
        }
        assert!(o.stdout.is_empty(), "{name}: stdout {}", text(&o.stdout));
        assert!(!out.exists(), "{name}: the output directory was created");
    }
}
