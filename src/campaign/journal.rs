//! The journal of a campaign folder (`journal.jsonl`): one line of JSON per completed run,
//! appended as the run finishes.
//!
//! The final files (`runs.csv`, `runs.json`, `summary.json`, `worst/`) are written once, when
//! the campaign ends or is stopped; a process killed outright (a second signal, SIGKILL, a
//! scheduler's kill after its grace time) writes none of them. The journal is what survives:
//! each line is written with one `write` call and synced to disk before the next run is
//! counted as done, so a resumed campaign ([`super::execute`]) finds every run that
//! completed. Lines come in the order the runs finish, which depends on the threads; the
//! rows are sorted when the final files are written, and the journal is removed once the
//! campaign is complete (it is then equal to `runs.json`).
//!
//! A process killed in the middle of a write can leave a last line without its newline:
//! that line is ignored (its run is run again). Any other line that does not read as a row
//! is an error: the folder was changed by hand.

use super::error::CampaignError;
use super::row::Row;
use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The journal's file name in a campaign folder.
pub const FILE: &str = "journal.jsonl";

/// A journal open for appending.
pub struct Journal {
    path: PathBuf,
    file: Mutex<File>,
}

fn io_error(path: &Path, action: &'static str) -> impl FnOnce(std::io::Error) -> CampaignError {
    let path = path.to_path_buf();
    move |source| CampaignError::Journal { path, action, source }
}

impl Journal {
    /// Opens (creates) the journal of the folder `dir` for appending, and returns the rows it
    /// already holds. A last line cut short by a kill is removed, so that the next row starts
    /// on a line of its own.
    pub fn open(dir: &Path) -> Result<(Self, Vec<Row>), CampaignError> {
        let path = dir.join(FILE);
        let (rows, complete) = read_lines(&path)?;
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io_error(&path, "open"))?;
        if file.metadata().map_err(io_error(&path, "read"))?.len() > complete {
            file.set_len(complete).map_err(io_error(&path, "truncate"))?;
        }
        let journal = Journal {
            path,
            file: Mutex::new(file),
        };
        Ok((journal, rows))
    }

    /// Appends the row of a completed run and syncs it to disk.
    pub fn append(&self, row: &Row) -> Result<(), CampaignError> {
        let mut line = serde_json::to_vec(row).expect("a row serializes");
        line.push(b'\n');
        // a panic elsewhere while the lock was held leaves the file itself intact
        let mut f = self.file.lock().unwrap_or_else(|e| e.into_inner());
        f.write_all(&line).map_err(io_error(&self.path, "append to"))?;
        f.sync_data().map_err(io_error(&self.path, "sync"))
    }
}

/// The rows of the journal at `path` and the length of its complete lines (none, 0 when
/// there is no journal).
fn read_lines(path: &Path) -> Result<(Vec<Row>, u64), CampaignError> {
    let text = match std::fs::read(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
        Err(e) => return Err(io_error(path, "read")(e)),
    };
    let complete = text.len() - text.iter().rev().take_while(|&&b| b != b'\n').count();
    let mut rows = Vec::new();
    for (k, line) in text[..complete].split(|&b| b == b'\n').enumerate() {
        if line.is_empty() {
            continue;
        }
        let row = serde_json::from_slice(line).map_err(|source| CampaignError::JournalLine {
            path: path.to_path_buf(),
            line: k + 1,
            source,
        })?;
        rows.push(row);
    }
    Ok((rows, complete as u64))
}

/// The rows in the journal of `dir` (none when there is no journal).
pub fn read(dir: &Path) -> Result<Vec<Row>, CampaignError> {
    Ok(read_lines(&dir.join(FILE))?.0)
}

/// Removes the journal of `dir` (the campaign is complete).
pub fn remove(dir: &Path) -> Result<(), CampaignError> {
    let path = dir.join(FILE);
    match std::fs::remove_file(&path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io_error(&path, "remove")(e)),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::run::{RunOutcome, RunStatus};
    use crate::control::AllocationMode;

    fn row(draw: u64) -> Row {
        Row {
            draw,
            allocation: AllocationMode::Qp,
            limit_scale: 1.1,
            parameters: vec![("m_p".into(), 9.5)],
            events: Vec::new(),
            outcome: RunOutcome {
                status: RunStatus::Ok,
                settled: true,
                segments: 2,
                segments_settled: 2,
                rms: Some(0.1),
                peak: Some(0.30000000000000004),
                last: Some(1e-9),
                worst_tail_ratio: Some(0.5),
                max_settling_time_s: None,
                saturation_fraction: Some(0.0),
                limit_fraction: Some(0.25),
                force_error_rms: Some(3.5),
                solver_fallbacks: Some(0),
                estimates_inside_boxes: Some(true),
                error: None,
            },
        }
    }

    #[test]
    fn rows_come_back_as_appended_and_a_line_cut_by_a_kill_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read(dir.path()).unwrap().is_empty(), "no journal, no rows");
        let (j, rows) = Journal::open(dir.path()).unwrap();
        assert!(rows.is_empty());
        j.append(&row(3)).unwrap();
        j.append(&row(1)).unwrap();
        drop(j);
        assert_eq!(read(dir.path()).unwrap(), [row(3), row(1)]);
        // a write cut short by a kill: ignored when read, removed when opened again
        let mut f = OpenOptions::new().append(true).open(dir.path().join(FILE)).unwrap();
        f.write_all(b"{\"draw\":7,\"alloc").unwrap();
        drop(f);
        assert_eq!(read(dir.path()).unwrap(), [row(3), row(1)]);
        let (j, rows) = Journal::open(dir.path()).unwrap();
        assert_eq!(rows, [row(3), row(1)]);
        j.append(&row(5)).unwrap();
        drop(j);
        assert_eq!(read(dir.path()).unwrap(), [row(3), row(1), row(5)]);
        // a line changed by hand is an error that names the line
        std::fs::write(dir.path().join(FILE), b"{\"draw\":1}\n").unwrap();
        let e = read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("journal.jsonl:1:"), "{e}");
        remove(dir.path()).unwrap();
        assert!(!dir.path().join(FILE).exists());
        remove(dir.path()).unwrap();
    }
}
