//! Running a campaign into its folder: stopped on request, resumed by running it again.
//!
//! [`Execution::open`] looks at the output folder first. A folder without `campaign.json` is
//! a new campaign (stale `runs.json` and journal in it are removed, so that nothing of an
//! unknown campaign is read later). A folder with one must hold the same campaign (scenario
//! text, seed, samples, shard, allocations, solver: [`Manifest::differs_from`]), or it is
//! refused; its completed runs ([`super::folder`]) are kept and only the other runs are run.
//! `campaign.json` is written before the first run, so that even a killed campaign's folder
//! says what it holds.
//!
//! [`Execution::run`] runs what is left on a thread pool. Each completed run is appended to
//! the journal at once; once `stop` is set no new run starts and the running ones end at their
//! next step (`interrupted`). Then the final files are written from every row (those kept
//! and those just run, sorted: the same bytes however the campaign was split in time), and
//! when every run has completed the journal is removed. A resumed campaign therefore ends
//! with the same files, byte for byte, as one that was never stopped.

use super::error::CampaignError;
use super::folder::{self, json_bytes, write_results, MANIFEST_FILE, RUNS_FILE};
use super::journal::{self, Journal};
use super::manifest::Manifest;
use super::plan::Campaign;
use super::row::{sort_rows, Row};
use super::run::SweepStatus;
use super::summary::CampaignSummary;
use crate::control::AllocationMode;
use crate::record::write_atomic;
use rayon::prelude::*;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// A campaign opened in its folder, ready to run what is left.
pub struct Execution<'a> {
    campaign: &'a Campaign,
    dir: PathBuf,
    journal: Journal,
    kept: Vec<Row>,
    todo: Vec<(u64, AllocationMode)>,
}

/// Removes `dir/name` if it is there.
fn remove_stale(dir: &Path, name: &str) -> Result<(), CampaignError> {
    let path = dir.join(name);
    match std::fs::remove_file(&path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(CampaignError::Journal {
            path,
            action: "remove",
            source: e,
        }),
        _ => Ok(()),
    }
}

impl<'a> Execution<'a> {
    /// Opens the folder `dir` for `campaign` (see the [module docs](self)).
    pub fn open(campaign: &'a Campaign, dir: &Path) -> Result<Self, CampaignError> {
        let m: &Manifest = &campaign.manifest;
        let resuming = match folder::read_manifest(dir)? {
            Some(found) => {
                if let Some(what) = m.differs_from(&found) {
                    return Err(CampaignError::OtherCampaign {
                        dir: dir.to_path_buf(),
                        what,
                    });
                }
                true
            }
            None => {
                remove_stale(dir, RUNS_FILE)?;
                remove_stale(dir, journal::FILE)?;
                false
            }
        };
        let stored = if resuming { folder::read_runs(dir)? } else { Vec::new() };
        write_atomic(&dir.join(MANIFEST_FILE), &json_bytes(m))?;
        let (journal, journaled) = Journal::open(dir)?;
        let kept = folder::completed_rows(dir, m, stored.into_iter().chain(journaled))?;
        let have: HashSet<(u64, &str)> = kept.iter().map(|r| (r.draw, r.allocation.name())).collect();
        let todo = m.runs().into_iter().filter(|&(i, a)| !have.contains(&(i, a.name()))).collect();
        Ok(Execution {
            campaign,
            dir: dir.to_path_buf(),
            journal,
            kept,
            todo,
        })
    }

    /// Completed runs found in the folder (not run again).
    pub fn kept(&self) -> usize {
        self.kept.len()
    }

    /// Runs left to run.
    pub fn left(&self) -> usize {
        self.todo.len()
    }

    /// Runs what is left on `jobs` threads (`done` is called after each run; a set `stop`
    /// starts no new run and ends the running ones at their next step), then writes the
    /// folder's files; returns the summary.
    pub fn run(self, jobs: usize, done: &(dyn Fn() + Sync), stop: &AtomicBool) -> Result<CampaignSummary, CampaignError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs.max(1))
            .build()
            .map_err(|source| CampaignError::Threads { jobs, source })?;
        let ran: Vec<Option<Row>> = pool.install(|| {
            self.todo
                .par_iter()
                .map(|&(i, mode)| {
                    if stop.load(Ordering::Relaxed) {
                        return Ok(None);
                    }
                    let row = self.campaign.run_one(i, mode, stop);
                    if row.outcome.status.completed() {
                        self.journal.append(&row)?;
                    }
                    done();
                    Ok(Some(row))
                })
                .collect::<Result<_, CampaignError>>()
        })?;
        let Execution {
            campaign,
            dir,
            journal,
            kept,
            ..
        } = self;
        drop(journal);
        let mut rows = kept;
        rows.extend(ran.into_iter().flatten());
        sort_rows(&mut rows);
        let summary = write_results(campaign, &rows, &dir)?;
        if summary.status == SweepStatus::Completed {
            journal::remove(&dir)?;
        }
        Ok(summary)
    }
}
