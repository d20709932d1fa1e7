//! Atomic output files, shared by every recorder: write to `<target>.tmp-<pid>-<n>` next to
//! the target (so the final rename stays on one file system), then sync and rename. A
//! half-written file never appears at the target path.

use super::RecordError;
use std::fs::{self, File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes the temporary files of several recorders in one process.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Creates the target's directory if needed and a new temporary file next to the target
/// (never an existing file). The caller removes it if it does not [`persist`] it.
pub(super) fn create_temp(target: &Path) -> Result<(PathBuf, File), RecordError> {
    let file_name = target
        .file_name()
        .ok_or_else(|| RecordError::Other(format!("{}: not a file path", target.display())))?;
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => {
            fs::create_dir_all(d).map_err(|source| RecordError::Io {
                path: d.display().to_string(),
                source,
            })?;
            d.to_path_buf()
        }
        _ => PathBuf::from("."),
    };
    let mut tmp_name = file_name.to_os_string();
    tmp_name.push(format!(
        ".tmp-{}-{}",
        std::process::id(),
        TMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let tmp = dir.join(tmp_name);
    let file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(|source| RecordError::Io {
            path: tmp.display().to_string(),
            source,
        })?;
    Ok((tmp, file))
}

/// Syncs the finished temporary file, closes it and renames it onto the target. On error the
/// temporary file is still there for the caller to remove.
pub(super) fn persist(file: File, tmp: &Path, target: &Path) -> Result<(), RecordError> {
    file.sync_all().map_err(|source| RecordError::Io {
        path: tmp.display().to_string(),
        source,
    })?;
    drop(file);
    fs::rename(tmp, target).map_err(|source| RecordError::Io {
        path: format!("{} -> {}", tmp.display(), target.display()),
        source,
    })?;
    sync_parent_dir(target);
    Ok(())
}

/// Makes the rename durable where the platform allows syncing a directory; best effort.
fn sync_parent_dir(path: &Path) {
    #[cfg(unix)]
    {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}
