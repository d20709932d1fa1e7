//! A campaign's folder: reading what it holds (its campaign, its completed runs) and writing
//! its files from the rows.
//!
//! The completed runs of a folder are the `ok` and `failed` rows of its `runs.json` and of its
//! journal ([`super::journal`]): `runs.json` is the state when the campaign was last written
//! (at its end, or when it was stopped), the journal every run completed since it started,
//! including those of a process killed before it could write anything. Interrupted rows are
//! not completed runs: a resumed campaign runs them again.

use super::error::CampaignError;
use super::manifest::{Manifest, FORMAT_VERSION};
use super::plan::Campaign;
use super::row::{sort_rows, Row};
use super::runs_csv::runs_csv;
use super::summary::{self, CampaignSummary};
use crate::record::write_atomic;
use serde::Serialize;
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// The file that says which campaign a folder holds.
pub const MANIFEST_FILE: &str = "campaign.json";
/// The rows of a campaign folder.
pub const RUNS_FILE: &str = "runs.json";

/// Pretty JSON with a final newline.
pub(super) fn json_bytes<T: Serialize>(v: &T) -> Vec<u8> {
    let mut b = serde_json::to_vec_pretty(v).expect("campaign data serializes");
    b.push(b'\n');
    b
}

/// Writes a campaign's folder from its rows: `campaign.json`, `runs.csv`, `runs.json`,
/// `summary.json` and `worst/` (stale `worst/*-draw*.toml` of an earlier campaign in the same
/// folder are removed). Returns the summary.
pub fn write_results(c: &Campaign, rows: &[Row], out: &Path) -> Result<CampaignSummary, CampaignError> {
    let params: Vec<String> = c.sweep.parameters.iter().map(|(k, _)| k.clone()).collect();
    let mut summary = summary::summarize(&c.manifest, rows);
    let worst_dir = out.join("worst");
    let mut files: Vec<(PathBuf, String)> = Vec::new();
    for w in &mut summary.worst {
        let name = format!("{}-draw{:05}.toml", w.allocation.name(), w.draw);
        let drawn = c.drawn(w.draw);
        files.push((worst_dir.join(&name), c.variant_text(w.draw, &drawn, Some(w.allocation))));
        w.file = format!("worst/{name}");
    }
    write_atomic(&out.join(MANIFEST_FILE), &json_bytes(&c.manifest))?;
    write_atomic(&out.join("runs.csv"), &runs_csv(rows, c.sweep.events.1, &params))?;
    write_atomic(&out.join(RUNS_FILE), &json_bytes(&rows))?;
    if let Ok(old) = std::fs::read_dir(&worst_dir) {
        for e in old.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.contains("-draw") && n.ends_with(".toml") && !files.iter().any(|(p, _)| p.ends_with(&n)) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    for (p, text) in &files {
        write_atomic(p, text.as_bytes())?;
    }
    write_atomic(&out.join("summary.json"), &json_bytes(&summary))?;
    Ok(summary)
}

/// Reads a campaign file (`campaign.json`, `runs.json`).
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, CampaignError> {
    let text = std::fs::read_to_string(path).map_err(|source| CampaignError::Unreadable {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| CampaignError::NotACampaignFile {
        path: path.to_path_buf(),
        source,
    })
}

/// The campaign of the folder `dir` (`None` when it has no `campaign.json`), checked to be of
/// this afc's format.
pub fn read_manifest(dir: &Path) -> Result<Option<Manifest>, CampaignError> {
    let path = dir.join(MANIFEST_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let m: Manifest = read_json(&path)?;
    if m.afc_campaign != FORMAT_VERSION {
        return Err(CampaignError::Format {
            dir: dir.to_path_buf(),
            found: m.afc_campaign,
            expected: FORMAT_VERSION,
        });
    }
    Ok(Some(m))
}

/// The rows of the folder's `runs.json` (none when it has none).
pub fn read_runs(dir: &Path) -> Result<Vec<Row>, CampaignError> {
    let path = dir.join(RUNS_FILE);
    if !path.exists() {
        return Ok(Vec::new());
    }
    read_json(&path)
}

/// The completed runs among `rows` (read from the folder `dir` of campaign `m`): one row per
/// run, sorted. A row of a run that `m` does not have is refused.
pub fn completed_rows(dir: &Path, m: &Manifest, rows: impl IntoIterator<Item = Row>) -> Result<Vec<Row>, CampaignError> {
    let runs: HashSet<(u64, &str)> = m.runs().into_iter().map(|(i, a)| (i, a.name())).collect();
    let mut kept: BTreeMap<(u64, &'static str), Row> = BTreeMap::new();
    for r in rows {
        if !runs.contains(&(r.draw, r.allocation.name())) {
            return Err(CampaignError::StrayRow {
                dir: dir.to_path_buf(),
                draw: r.draw,
                allocation: r.allocation,
            });
        }
        if r.outcome.status.completed() {
            kept.entry((r.draw, r.allocation.name())).or_insert(r);
        }
    }
    let mut rows: Vec<Row> = kept.into_values().collect();
    sort_rows(&mut rows);
    Ok(rows)
}

/// The completed runs the folder `dir` of campaign `m` holds: those of its `runs.json` and
/// of its journal.
pub fn stored_rows(dir: &Path, m: &Manifest) -> Result<Vec<Row>, CampaignError> {
    let mut rows = read_runs(dir)?;
    rows.extend(super::journal::read(dir)?);
    completed_rows(dir, m, rows)
}
