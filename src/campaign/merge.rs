//! `afc sweep-merge`: shard folders joined into one campaign folder.
//!
//! A folder given is a shard folder (it has a `campaign.json`), or the folder that holds the
//! `shard-I-of-N` folders (each of them is taken). Every shard must be of the same campaign
//! (same scenario text, seed, samples, allocations, solver and number of worst cases, same
//! shard count), every shard index must appear exactly once, and each shard must be
//! complete: a completed run (ok or failed) for every run of its draws, and nothing else. An
//! interrupted shard, or one still running, is refused with how many of its draws lack a
//! completed run; resumed to its end (its `afc sweep` command run again) it merges. The
//! merged rows are sorted and written by the same code as an unsharded campaign, so the
//! merged folder equals the unsharded one byte for byte.

use super::error::CampaignError;
use super::folder::{read_manifest, stored_rows, write_results, MANIFEST_FILE};
use super::manifest::Manifest;
use super::plan::Campaign;
use super::row::{sort_rows, Row};
use super::summary::CampaignSummary;
use crate::scenario;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The shard index and count of a folder named `shard-I-of-N`.
fn shard_dir_name(name: &str) -> Option<(u64, u64)> {
    let (i, n) = name.strip_prefix("shard-")?.split_once("-of-")?;
    Some((i.parse().ok()?, n.parse().ok()?))
}

/// The shard folders that `dirs` name: each folder with a `campaign.json` itself, any other
/// the `shard-I-of-N` folders in it (by shard count, then index).
pub fn shard_dirs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, CampaignError> {
    let mut out = Vec::new();
    for dir in dirs {
        if dir.join(MANIFEST_FILE).exists() {
            out.push(dir.clone());
            continue;
        }
        let mut inner: Vec<((u64, u64), PathBuf)> = std::fs::read_dir(dir)
            .map_err(|source| CampaignError::Unreadable { path: dir.clone(), source })?
            .flatten()
            .filter(|e| e.path().is_dir())
            .filter_map(|e| shard_dir_name(&e.file_name().to_string_lossy()).map(|(i, n)| ((n, i), e.path())))
            .collect();
        if inner.is_empty() {
            return Err(CampaignError::NoCampaign { dir: dir.clone() });
        }
        inner.sort();
        out.extend(inner.into_iter().map(|(_, p)| p));
    }
    Ok(out)
}

/// The campaign of the merged shards (folders as [`shard_dirs`] takes them) and its rows,
/// checked.
pub fn gather(dirs: &[PathBuf]) -> Result<(Manifest, Vec<Row>), CampaignError> {
    let dirs = shard_dirs(dirs)?;
    if dirs.is_empty() {
        return Err(CampaignError::NoShards);
    }
    let mut first: Option<(Manifest, &Path)> = None;
    let mut seen: Vec<Option<&Path>> = Vec::new();
    let mut rows = Vec::new();
    for dir in &dirs {
        let Some(m) = read_manifest(dir)? else {
            return Err(CampaignError::NoCampaign { dir: dir.clone() });
        };
        let Some(shard) = m.shard else {
            return Err(CampaignError::NotAShard { dir: dir.clone() });
        };
        match &first {
            None => {
                seen = vec![None; shard.count as usize];
                first = Some((m.clone(), dir));
            }
            Some((f, fdir)) => {
                let same = Manifest { shard: None, ..m.clone() } == Manifest { shard: None, ..f.clone() };
                if !same || f.shard.map(|s| s.count) != Some(shard.count) {
                    return Err(CampaignError::DifferentCampaigns {
                        first: fdir.to_path_buf(),
                        other: dir.clone(),
                    });
                }
            }
        }
        if let Some(other) = seen[shard.index as usize] {
            return Err(CampaignError::DuplicateShard {
                first: other.to_path_buf(),
                other: dir.clone(),
                shard,
            });
        }
        seen[shard.index as usize] = Some(dir);
        // (a row of a run the shard does not have is refused as it is read)
        let shard_rows = stored_rows(dir, &m)?;
        let expected = m.runs();
        if shard_rows.len() != expected.len() {
            let mut per_draw: HashMap<u64, usize> = HashMap::new();
            for r in &shard_rows {
                *per_draw.entry(r.draw).or_default() += 1;
            }
            let lacking = m
                .draws()
                .into_iter()
                .filter(|i| per_draw.get(i).copied().unwrap_or(0) < m.allocations.len())
                .count();
            return Err(CampaignError::Incomplete {
                dir: dir.clone(),
                lacking,
                draws: m.draws().len(),
                missing: expected.len() - shard_rows.len(),
                runs: expected.len(),
            });
        }
        rows.extend(shard_rows);
    }
    let (manifest, _) = first.expect("at least one folder");
    let missing: Vec<u64> = seen
        .iter()
        .enumerate()
        .filter(|(_, d)| d.is_none())
        .map(|(i, _)| i as u64)
        .collect();
    if !missing.is_empty() {
        return Err(CampaignError::MissingShards {
            missing,
            count: seen.len() as u64,
        });
    }
    sort_rows(&mut rows);
    if rows
        .windows(2)
        .any(|w| w[0].draw == w[1].draw && w[0].allocation == w[1].allocation)
    {
        return Err(CampaignError::DuplicateRun);
    }
    Ok((Manifest { shard: None, ..manifest }, rows))
}

/// Merges shard folders into `out`; returns the merged campaign's summary and the number of
/// shards.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(CampaignSummary, usize), CampaignError> {
    let (manifest, rows) = gather(dirs)?;
    let shards = shard_dirs(dirs)?.len();
    let file = format!("{}.toml", manifest.scenario);
    let base = scenario::parse(&manifest.scenario, &file, &manifest.scenario_text).map_err(CampaignError::StoredScenario)?;
    let campaign = Campaign::new(base, manifest)?;
    Ok((write_results(&campaign, &rows, out)?, shards))
}
