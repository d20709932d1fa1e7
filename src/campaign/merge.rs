//! `afc sweep-merge`: shard folders joined into one campaign folder.
//!
//! Every folder must hold a shard of the same campaign (same scenario text, seed, samples,
//! allocations, solver and number of worst cases, same shard count), every shard index must
//! appear exactly once, and each shard's rows must be exactly the runs of its draws. The
//! merged rows are sorted and written by the same code as an unsharded campaign, so the
//! merged folder equals the unsharded one byte for byte.

use super::{sort_rows, write_results, Campaign, CampaignError, Manifest, Row};
use crate::scenario;
use std::path::{Path, PathBuf};

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, CampaignError> {
    let text = std::fs::read_to_string(path).map_err(|e| CampaignError::Input(format!("{}: cannot read: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| CampaignError::Input(format!("{}: not a campaign file: {e}", path.display())))
}

/// The campaign of the merged shards and its rows, checked.
pub fn gather(dirs: &[PathBuf]) -> Result<(Manifest, Vec<Row>), CampaignError> {
    let bad = |m: String| Err(CampaignError::Input(m));
    if dirs.is_empty() {
        return bad("expected at least one shard folder".into());
    }
    let mut first: Option<(Manifest, &Path)> = None;
    let mut seen: Vec<Option<&Path>> = Vec::new();
    let mut rows = Vec::new();
    for dir in dirs {
        let m: Manifest = read_json(&dir.join("campaign.json"))?;
        if m.afc_campaign != super::FORMAT_VERSION {
            return bad(format!(
                "{}: campaign format {} (this afc reads {})",
                dir.display(),
                m.afc_campaign,
                super::FORMAT_VERSION
            ));
        }
        let Some(shard) = m.shard else {
            return bad(format!("{}: not a shard (a whole campaign); nothing to merge", dir.display()));
        };
        match &first {
            None => {
                seen = vec![None; shard.count as usize];
                first = Some((m.clone(), dir));
            }
            Some((f, fdir)) => {
                let same = Manifest { shard: None, ..m.clone() } == Manifest { shard: None, ..f.clone() };
                if !same || f.shard.map(|s| s.count) != Some(shard.count) {
                    return bad(format!(
                        "{} and {}: shards of different campaigns (scenario, seed, samples, allocations, solver, worst or shard count differ)",
                        fdir.display(),
                        dir.display()
                    ));
                }
            }
        }
        if let Some(other) = seen[shard.index as usize] {
            return bad(format!("{} and {}: both are shard {shard}", other.display(), dir.display()));
        }
        seen[shard.index as usize] = Some(dir);
        let shard_rows: Vec<Row> = read_json(&dir.join("runs.json"))?;
        let expected = (0..m.samples).filter(|&i| shard.has(i)).count() * m.allocations.len();
        let foreign = shard_rows.iter().find(|r| !shard.has(r.draw) || r.draw >= m.samples);
        if let Some(r) = foreign {
            return bad(format!("{}: draw {} is not one of shard {shard}", dir.display(), r.draw));
        }
        if shard_rows.len() != expected {
            return bad(format!(
                "{}: {} rows, expected {expected} (the shard is incomplete or was changed)",
                dir.display(),
                shard_rows.len()
            ));
        }
        rows.extend(shard_rows);
    }
    let (manifest, _) = first.expect("at least one folder");
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, d)| d.is_none())
        .map(|(i, _)| i.to_string())
        .collect();
    if !missing.is_empty() {
        return bad(format!(
            "missing shard(s) {} of {}; pass every shard folder",
            missing.join(", "),
            seen.len()
        ));
    }
    sort_rows(&mut rows);
    if rows
        .windows(2)
        .any(|w| w[0].draw == w[1].draw && w[0].allocation == w[1].allocation)
    {
        return bad("a run appears twice across the shards".into());
    }
    Ok((Manifest { shard: None, ..manifest }, rows))
}

/// Merges shard folders into `out`; returns the campaign and its summary.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<super::summary::CampaignSummary, CampaignError> {
    let (manifest, rows) = gather(dirs)?;
    let file = format!("{}.toml", manifest.scenario);
    let base = scenario::parse(&manifest.scenario, &file, &manifest.scenario_text)
        .map_err(|e| CampaignError::Input(format!("the shards' scenario no longer validates: {e}")))?;
    let campaign = Campaign::new(base, manifest)?;
    write_results(&campaign, &rows, out)
}
