//! `afc sweep-merge`: shard folders joined into one campaign folder.
//!
//! Every folder must hold a shard of the same campaign (same scenario text, seed, samples,
//! allocations, solver and number of worst cases, same shard count), every shard index must
//! appear exactly once, and each shard's rows must be exactly the runs of its draws. The
//! merged rows are sorted and written by the same code as an unsharded campaign, so the
//! merged folder equals the unsharded one byte for byte.

use super::error::CampaignError;
use super::folder::{read_json, write_results};
use super::manifest::{Manifest, FORMAT_VERSION};
use super::plan::Campaign;
use super::row::{sort_rows, Row};
use super::summary::CampaignSummary;
use crate::scenario;
use std::path::{Path, PathBuf};

/// The campaign of the merged shards and its rows, checked.
pub fn gather(dirs: &[PathBuf]) -> Result<(Manifest, Vec<Row>), CampaignError> {
    if dirs.is_empty() {
        return Err(CampaignError::NoShards);
    }
    let mut first: Option<(Manifest, &Path)> = None;
    let mut seen: Vec<Option<&Path>> = Vec::new();
    let mut rows = Vec::new();
    for dir in dirs {
        let m: Manifest = read_json(&dir.join("campaign.json"))?;
        if m.afc_campaign != FORMAT_VERSION {
            return Err(CampaignError::Format {
                dir: dir.clone(),
                found: m.afc_campaign,
                expected: FORMAT_VERSION,
            });
        }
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
        let shard_rows: Vec<Row> = read_json(&dir.join("runs.json"))?;
        let expected = (0..m.samples).filter(|&i| shard.has(i)).count() * m.allocations.len();
        let foreign = shard_rows.iter().find(|r| !shard.has(r.draw) || r.draw >= m.samples);
        if let Some(r) = foreign {
            return Err(CampaignError::ForeignDraw {
                dir: dir.clone(),
                draw: r.draw,
                shard,
            });
        }
        if shard_rows.len() != expected {
            return Err(CampaignError::RowCount {
                dir: dir.clone(),
                rows: shard_rows.len(),
                expected,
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

/// Merges shard folders into `out`; returns the campaign and its summary.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<CampaignSummary, CampaignError> {
    let (manifest, rows) = gather(dirs)?;
    let file = format!("{}.toml", manifest.scenario);
    let base = scenario::parse(&manifest.scenario, &file, &manifest.scenario_text).map_err(CampaignError::StoredScenario)?;
    let campaign = Campaign::new(base, manifest)?;
    write_results(&campaign, &rows, out)
}
