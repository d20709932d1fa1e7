//! Writing a campaign's folder from its rows.

use super::error::CampaignError;
use super::plan::Campaign;
use super::row::Row;
use super::runs_csv::runs_csv;
use super::summary::{self, CampaignSummary};
use crate::record::write_atomic;
use serde::Serialize;
use std::path::{Path, PathBuf};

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
    write_atomic(&out.join("campaign.json"), &json_bytes(&c.manifest))?;
    write_atomic(&out.join("runs.csv"), &runs_csv(rows, c.sweep.events.1, &params))?;
    write_atomic(&out.join("runs.json"), &json_bytes(&rows))?;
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
