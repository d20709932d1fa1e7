//! The atomic output file of every file recorder: bytes go through a buffer into a new
//! temporary file next to the target (`<name>.tmp-<pid>-XXXXXX`, so that the final rename
//! stays on one file system); [`OutputFile::commit`] flushes and syncs it, renames it onto the
//! target and syncs the directory. Dropped uncommitted, or on any error, the temporary file is
//! removed: a half-written file never appears at the target path.
//!
//! # Temporary files on the exits that run no destructor
//!
//! * Every temporary file is listed in a process-wide registry while it exists;
//!   [`remove_temp_files`] removes them all. The second SIGINT/SIGTERM (which exits at once,
//!   see `crate::interrupt`) calls it before `exit(130)`.
//! * A run killed outright (SIGKILL, power loss) leaves its temporary files. Their name holds
//!   the writer's process id, so [`OutputFile::create`] first removes, in the directory it is
//!   about to write to, every afc temporary file (`<stem>.{mcap,svg,csv}.tmp-<pid>-XXXXXX`)
//!   whose process is no longer alive. Files of a live afc (another run writing to the same
//!   folder) are left alone; a pid reused since by an unrelated process keeps its stale files
//!   until a later run.

use std::fs;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use tempfile::NamedTempFile;

use super::{IoAction, RecordError};

const BUFFER: usize = 1 << 16;

/// The extensions of the files afc writes; only their temporary files are ever removed as stale.
const OUTPUT_EXTENSIONS: [&str; 3] = ["mcap", "svg", "csv"];

/// The temporary files of this process that exist now.
static TEMP_FILES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn temp_files() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // a panic while the lock was held leaves the list itself intact
    TEMP_FILES.lock().unwrap_or_else(|e| e.into_inner())
}

/// Removes every temporary file this process has open (for an exit that runs no destructor).
/// Returns how many were removed.
pub fn remove_temp_files() -> usize {
    let files = temp_files();
    files.iter().filter(|p| fs::remove_file(p).is_ok()).count()
}

/// The temporary files this process has open now.
pub fn open_temp_files() -> Vec<PathBuf> {
    temp_files().clone()
}

/// A registry entry, removed when dropped (after the file was renamed or removed).
struct Registered(PathBuf);

impl Drop for Registered {
    fn drop(&mut self) {
        let mut files = temp_files();
        if let Some(i) = files.iter().position(|p| *p == self.0) {
            files.swap_remove(i);
        }
    }
}

/// The process id in an afc temporary file's name `<stem>.<ext>.tmp-<pid>-XXXXXX` (`ext` one
/// of `mcap`, `svg`, `csv`; `XXXXXX` six letters or digits), or `None` for any other name.
pub fn temp_file_pid(name: &str) -> Option<u32> {
    let (target, rest) = name.rsplit_once(".tmp-")?;
    let (_, ext) = target.rsplit_once('.')?;
    if !OUTPUT_EXTENSIONS.contains(&ext) {
        return None;
    }
    let (pid, random) = rest.split_once('-')?;
    if random.len() != RANDOM_LEN || !random.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return None;
    }
    if pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    pid.parse().ok()
}

const RANDOM_LEN: usize = 6;

/// Whether process `pid` exists (a process of another user counts as alive).
#[cfg(unix)]
fn process_alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return true;
    };
    if pid <= 0 {
        return true;
    }
    // signal 0: the existence and permission checks only
    // SAFETY: kill with signal 0 sends nothing
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

#[cfg(not(unix))]
fn process_alive(_pid: u32) -> bool {
    true
}

/// Removes the afc temporary files in `dir` left by processes that no longer exist (a run
/// killed outright); returns their names. Errors (an unreadable directory, a file removed
/// meanwhile) are ignored: this is housekeeping, the run goes on.
pub fn remove_stale_temp_files(dir: &Path) -> Vec<String> {
    let own = std::process::id();
    let mut removed = Vec::new();
    let Ok(entries) = fs::read_dir(dir) else {
        return removed;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = temp_file_pid(&name) else { continue };
        if pid == own || process_alive(pid) {
            continue;
        }
        if e.file_type().is_ok_and(|t| t.is_file()) && fs::remove_file(e.path()).is_ok() {
            removed.push(name);
        }
    }
    removed.sort();
    removed
}

/// A temporary file on its way to becoming `target`.
pub struct OutputFile {
    target: PathBuf,
    out: BufWriter<NamedTempFile>,
    /// dropped after `out`: the file is renamed or removed before it leaves the registry
    registered: Registered,
}

impl OutputFile {
    /// Creates the target's directory if needed and a new temporary file next to the target.
    pub fn create(target: &Path) -> Result<Self, RecordError> {
        let io = |action, source| RecordError::Io {
            path: target.to_path_buf(),
            action,
            source,
        };
        let name = target.file_name().ok_or_else(|| RecordError::NotAFile {
            path: target.to_path_buf(),
        })?;
        let dir = parent(target);
        fs::create_dir_all(dir).map_err(|source| RecordError::Io {
            path: dir.to_path_buf(),
            action: IoAction::CreateDir,
            source,
        })?;
        remove_stale_temp_files(dir);
        let mut prefix = name.to_os_string();
        prefix.push(format!(".tmp-{}-", std::process::id()));
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).rand_bytes(RANDOM_LEN);
        // the mode a plain `File::create` gives (the umask applies), not tempfile's 0600
        #[cfg(unix)]
        builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
        // registered under the lock, so that a concurrent `remove_temp_files` sees it
        let mut files = temp_files();
        let tmp = builder.tempfile_in(dir).map_err(|e| io(IoAction::CreateTemp, e))?;
        files.push(tmp.path().to_path_buf());
        drop(files);
        let registered = Registered(tmp.path().to_path_buf());
        Ok(OutputFile {
            target: target.to_path_buf(),
            out: BufWriter::with_capacity(BUFFER, tmp),
            registered,
        })
    }

    /// The path the file will have once committed.
    pub fn target(&self) -> &Path {
        &self.target
    }

    fn io(&self, action: IoAction, source: io::Error) -> RecordError {
        RecordError::Io {
            path: self.target.clone(),
            action,
            source,
        }
    }

    /// Appends `bytes`.
    pub fn put(&mut self, bytes: &[u8]) -> Result<(), RecordError> {
        self.out.write_all(bytes).map_err(|e| self.io(IoAction::Write, e))
    }

    /// Flushes and syncs the file, renames it onto the target and syncs the directory (best
    /// effort: not every platform can). On error the temporary file is removed.
    pub fn commit(self) -> Result<(), RecordError> {
        let OutputFile { target, out, registered } = self;
        let io = |action, source| RecordError::Io {
            path: target.clone(),
            action,
            source,
        };
        let tmp = out.into_inner().map_err(|e| io(IoAction::Write, e.into_error()))?;
        tmp.as_file().sync_all().map_err(|e| io(IoAction::Sync, e))?;
        // a failed rename hands the file back inside the error, which removes it when dropped
        tmp.persist(&target).map_err(|e| io(IoAction::Rename, e.error))?;
        drop(registered);
        #[cfg(unix)]
        if let Ok(d) = fs::File::open(parent(&target)) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// The directory of `path` ("." for a bare file name).
fn parent(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// For writers that take the file (the MCAP writer): plain I/O errors, which they wrap.
impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.out.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

impl Seek for OutputFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.out.seek(pos)
    }
}

/// Writes `bytes` to `path` atomically (a temporary file next to it, synced and renamed onto
/// it): a half-written file never appears at `path`. For outputs that are not recorders
/// (campaign tables, redrawn figures).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RecordError> {
    let mut f = OutputFile::create(path)?;
    f.put(bytes)?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::fixtures::TestDir;

    #[test]
    fn commit_renames_and_drop_removes() {
        let dir = TestDir::new();
        let target = dir.join("sub/out.txt");
        let mut f = OutputFile::create(&target).unwrap();
        f.put(b"hello ").unwrap();
        f.put(b"world").unwrap();
        let tmp: Vec<String> = fs::read_dir(dir.join("sub"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(tmp.len(), 1);
        assert!(tmp[0].starts_with("out.txt.tmp-"), "{tmp:?}");
        assert!(!target.exists());
        f.commit().unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"hello world");
        assert_eq!(fs::read_dir(dir.join("sub")).unwrap().count(), 1);

        let mut f = OutputFile::create(&target).unwrap();
        f.put(b"never").unwrap();
        drop(f);
        assert_eq!(fs::read(&target).unwrap(), b"hello world");
        assert_eq!(fs::read_dir(dir.join("sub")).unwrap().count(), 1);
    }

    #[test]
    fn the_temporary_name_holds_the_pid_and_is_registered_while_open() {
        let dir = TestDir::new();
        let target = dir.join("run.mcap");
        let f = OutputFile::create(&target).unwrap();
        let names = dir.entries();
        assert_eq!(names.len(), 1);
        assert_eq!(temp_file_pid(&names[0]), Some(std::process::id()), "{names:?}");
        let tmp = dir.join(&names[0]);
        assert!(open_temp_files().contains(&tmp));
        f.commit().unwrap();
        assert!(!open_temp_files().contains(&tmp));
        let f = OutputFile::create(&target).unwrap();
        let tmp = dir.entries().into_iter().find(|n| n != "run.mcap").unwrap();
        assert!(open_temp_files().contains(&dir.join(&tmp)));
        drop(f);
        assert!(!open_temp_files().contains(&dir.join(&tmp)));
        assert_eq!(dir.entries(), ["run.mcap"]);
    }

    #[test]
    fn temp_file_names() {
        assert_eq!(temp_file_pid("qp.mcap.tmp-1234-aB3xYz"), Some(1234));
        assert_eq!(temp_file_pid("a.b.svg.tmp-7-000000"), Some(7));
        assert_eq!(temp_file_pid("fixed.csv.tmp-99-abcdef"), Some(99));
        for other in [
            "qp.mcap",
            "qp.mcap.tmp-abcdef",
            "qp.mcap.tmp--abcdef",
            "qp.mcap.tmp-12-abcde",
            "qp.mcap.tmp-12-abcdefg",
            "qp.mcap.tmp-1x-abcdef",
            "notes.txt.tmp-12-abcdef",
            "mcap.tmp-12-abcdef",
        ] {
            assert_eq!(temp_file_pid(other), None, "{other}");
        }
    }

    #[cfg(unix)]
    #[test]
    fn stale_temp_files_of_dead_processes_are_removed() {
        let dir = TestDir::new();
        // a process id that is certainly dead: a child that has exited and been reaped
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let own = std::process::id();
        let names = [
            format!("qp.mcap.tmp-{dead}-aaaaaa"),
            format!("fixed.svg.tmp-{dead}-bbbbbb"),
            format!("qp.mcap.tmp-{own}-cccccc"),
            format!("notes.txt.tmp-{dead}-dddddd"),
            "qp.mcap.tmp-eeeeee".to_string(),
            "qp.mcap".to_string(),
        ];
        for n in &names {
            fs::write(dir.join(n), b"x").unwrap();
        }
        // pid 1 is alive (and not ours)
        fs::write(dir.join("other.csv.tmp-1-ffffff"), b"x").unwrap();
        let removed = remove_stale_temp_files(dir.path());
        assert_eq!(removed, [names[1].clone(), names[0].clone()]);
        let mut left: Vec<String> = names[2..].to_vec();
        left.push("other.csv.tmp-1-ffffff".into());
        left.sort();
        assert_eq!(dir.entries(), left);
        // creating an output removes them too
        fs::write(dir.join(&names[0]), b"x").unwrap();
        OutputFile::create(&dir.join("qp.mcap")).unwrap().commit().unwrap();
        assert!(!dir.entries().contains(&names[0]));
    }

    #[cfg(unix)]
    #[test]
    fn the_file_gets_the_usual_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = TestDir::new();
        let target = dir.join("out.txt");
        OutputFile::create(&target).unwrap().commit().unwrap();
        let plain = dir.join("plain.txt");
        fs::File::create(&plain).unwrap();
        let mode = |p: &Path| fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&target), mode(&plain));
    }

    #[test]
    fn errors_name_the_target() {
        let dir = TestDir::new();
        let err = OutputFile::create(&dir.join("..")).err().unwrap();
        assert!(matches!(err, RecordError::NotAFile { .. }), "{err}");
        // a directory where the target's directory should be
        fs::write(dir.join("file"), b"").unwrap();
        let err = OutputFile::create(&dir.join("file/out.txt")).err().unwrap();
        assert!(
            matches!(
                err,
                RecordError::Io {
                    action: IoAction::CreateDir,
                    ..
                }
            ),
            "{err}"
        );
        assert!(
            err.to_string()
                .starts_with(&format!("{}: cannot create the directory: ", dir.join("file").display())),
            "{err}"
        );
        // the rename fails onto a non-empty directory: nothing is left behind
        fs::create_dir(dir.join("taken")).unwrap();
        fs::write(dir.join("taken/x"), b"").unwrap();
        let f = OutputFile::create(&dir.join("taken")).unwrap();
        let err = f.commit().unwrap_err();
        assert!(
            matches!(
                err,
                RecordError::Io {
                    action: IoAction::Rename,
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(dir.entries(), ["file", "taken"]);
    }
}
