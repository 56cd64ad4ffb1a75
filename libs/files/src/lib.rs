//! Files that survive crashes. A reader sees either the old or the new content of a file written
//! with [`write_atomically`], never half of it; an [`AppendLog`] loses at most the line being
//! written when the process dies.

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// An I/O error with the file it happened on.
#[derive(Debug, thiserror::Error)]
#[error("{}: {reason}", path.display())]
pub struct FileError {
    pub path: PathBuf,
    pub reason: String,
}

fn error(path: &Path, what: &str, e: io::Error) -> FileError {
    FileError {
        path: path.to_path_buf(),
        reason: format!("{what}: {e}"),
    }
}

/// Creates the folder that will hold `path`.
pub fn create_parent(path: &Path) -> Result<(), FileError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| error(dir, "cannot create folder", e))?;
    }
    Ok(())
}

/// The temporary name `path` is written under before the rename: same folder (a rename across
/// file systems is not atomic), a name no reader looks for.
fn temporary_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp.{}", std::process::id()));
    path.with_file_name(name)
}

/// A fault seam for tests of what a full disk does: with `PIXELNAV_FILES_FULL_AFTER_BYTES=N` in
/// its environment, a process's writes through this crate fail as on a full disk (ENOSPC) once
/// they would pass N bytes in all. Unset (always, outside tests), it costs one load.
fn charge(bytes: usize) -> io::Result<()> {
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicU64, Ordering};
    static LIMIT: OnceLock<Option<u64>> = OnceLock::new();
    static USED: AtomicU64 = AtomicU64::new(0);
    let limit = LIMIT.get_or_init(|| {
        std::env::var("PIXELNAV_FILES_FULL_AFTER_BYTES")
            .ok()
            .and_then(|v| v.parse().ok())
    });
    match limit {
        Some(limit) if USED.fetch_add(bytes as u64, Ordering::Relaxed) + bytes as u64 > *limit => {
            Err(io::Error::new(
                io::ErrorKind::StorageFull,
                "No space left on device (PIXELNAV_FILES_FULL_AFTER_BYTES)",
            ))
        }
        _ => Ok(()),
    }
}

/// Writes `bytes` to `path` through a temporary file, fsync and rename.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    create_parent(path)?;
    let tmp = temporary_name(path);
    let written = (|| -> io::Result<()> {
        let mut f = File::create(&tmp)?;
        charge(bytes.len())?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(error(&tmp, "cannot write", e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        error(path, "cannot rename into place", e)
    })
}

/// A line-oriented log (CSV, JSON lines) that is flushed after every line, so a crash loses at
/// most the line being written. A header is written only when the file is new.
pub struct AppendLog {
    path: PathBuf,
    out: BufWriter<File>,
    lines: u64,
    /// 1 when the log has a header line.
    header_lines: u64,
}

impl AppendLog {
    pub fn open(path: &Path, header: Option<&str>) -> Result<AppendLog, FileError> {
        create_parent(path)?;
        let is_new = !path.exists()
            || std::fs::metadata(path)
                .map(|m| m.len() == 0)
                .unwrap_or(true);
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| error(path, "cannot open for appending", e))?;
        let mut log = AppendLog {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            lines: 0,
            header_lines: header.is_some() as u64,
        };
        if let (true, Some(h)) = (is_new, header) {
            log.line(h)?;
            log.lines = 0;
        }
        Ok(log)
    }

    /// Appends one line (the newline is added) and flushes it to the kernel.
    pub fn line(&mut self, text: &str) -> Result<(), FileError> {
        let r = charge(text.len() + 1)
            .and_then(|_| self.out.write_all(text.as_bytes()))
            .and_then(|_| self.out.write_all(b"\n"))
            .and_then(|_| self.out.flush());
        r.map_err(|e| error(&self.path, "cannot append", e))?;
        self.lines += 1;
        Ok(())
    }

    /// Lines appended through this handle (the header not counted).
    pub fn lines(&self) -> u64 {
        self.lines
    }

    /// Flushes to the device (at the end of a session, or before reporting it saved).
    pub fn sync(&mut self) -> Result<(), FileError> {
        self.out
            .flush()
            .and_then(|_| self.out.get_ref().sync_all())
            .map_err(|e| error(&self.path, "cannot sync", e))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Cuts the log back to its header and its first `n` lines, in place (a truncation needs no
    /// free space, so it works on a full disk); a line cut off by a failed write goes too. Lines
    /// still buffered are dropped, never written after the cut.
    pub fn keep_first(&mut self, n: u64) -> Result<(), FileError> {
        let reopened = OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(|e| error(&self.path, "cannot reopen", e))?;
        let (file, _unwritten) =
            std::mem::replace(&mut self.out, BufWriter::new(reopened)).into_parts();
        drop(file);
        let text = std::fs::read(&self.path).map_err(|e| error(&self.path, "cannot read", e))?;
        let keep = self.header_lines + n;
        let end = text
            .iter()
            .enumerate()
            .filter(|(_, b)| **b == b'\n')
            .nth(keep.saturating_sub(1) as usize)
            .map(|(i, _)| i + 1);
        let end = match (keep, end) {
            (0, _) => 0,
            (_, Some(end)) => end,
            // Fewer complete lines than that: only a cut-off last line can go.
            (_, None) => text.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1),
        };
        self.out
            .get_ref()
            .set_len(end as u64)
            .map_err(|e| error(&self.path, "cannot truncate", e))?;
        self.lines = self.lines.min(n);
        Ok(())
    }
}

/// A new file for writers that need `Write + Seek` (an MCAP writer), unbuffered, its writes
/// counted by the same full-disk fault seam as every other write of this crate.
pub struct SeamFile {
    path: PathBuf,
    file: File,
}

impl SeamFile {
    /// Creates `path` (and its folder); an existing file is an error, never overwritten.
    pub fn create_new(path: &Path) -> Result<SeamFile, FileError> {
        create_parent(path)?;
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| error(path, "cannot create", e))?;
        Ok(SeamFile {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Flushes to the device.
    pub fn sync(&self) -> Result<(), FileError> {
        self.file
            .sync_all()
            .map_err(|e| error(&self.path, "cannot sync", e))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Write for SeamFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        charge(buf.len())?;
        self.file.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl io::Seek for SeamFile {
    fn seek(&mut self, pos: io::SeekFrom) -> io::Result<u64> {
        self.file.seek(pos)
    }
}

/// The images of a folder (.png, .jpg, .jpeg, any case), sorted by name: the frame order of a
/// recorded or taught run.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>, FileError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| error(dir, "cannot list images", e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension()
                    .and_then(|e| e.to_str())
                    .map(|e| e.to_ascii_lowercase())
                    .as_deref(),
                Some("png" | "jpg" | "jpeg")
            )
        })
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(FileError {
            path: dir.to_path_buf(),
            reason: "no .png or .jpg images".into(),
        });
    }
    Ok(v)
}

/// A fresh, empty folder of this process under the system's temporary folder,
/// `pixelnav-TAG-PID`: for tests and tools that need real files to work on.
pub fn scratch_dir(tag: &str) -> Result<PathBuf, FileError> {
    let dir = std::env::temp_dir().join(format!("pixelnav-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| error(&dir, "cannot create", e))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = scratch_dir(&format!("files-{name}")).unwrap();
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let d = scratch("atomic");
        let p = d.join("sub/out.txt");
        write_atomically(&p, b"one").unwrap();
        write_atomically(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(p.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("out.txt")]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn atomic_write_into_a_file_path_names_it() {
        let d = scratch("blocked");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("file"), b"x").unwrap();
        let e = write_atomically(&d.join("file/inner.txt"), b"y").unwrap_err();
        assert!(e.path.ends_with("file"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn append_log_writes_the_header_once_and_keeps_earlier_lines() {
        let d = scratch("append");
        let p = d.join("log.csv");
        {
            let mut log = AppendLog::open(&p, Some("a,b")).unwrap();
            log.line("1,2").unwrap();
            assert_eq!(log.lines(), 1);
        }
        {
            let mut log = AppendLog::open(&p, Some("a,b")).unwrap();
            log.line("3,4").unwrap();
            log.sync().unwrap();
        }
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n1,2\n3,4\n");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_log_cut_back_keeps_its_header_and_first_lines_and_drops_a_cut_off_line() {
        let d = scratch("keep-first");
        let p = d.join("log.csv");
        let mut log = AppendLog::open(&p, Some("a,b")).unwrap();
        for i in 0..4 {
            log.line(&format!("{i},{i}")).unwrap();
        }
        log.keep_first(2).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n0,0\n1,1\n");
        assert_eq!(log.lines(), 2);
        log.line("2,2").unwrap();
        // What a failed write leaves: half a line.
        std::fs::OpenOptions::new()
            .append(true)
            .open(&p)
            .unwrap()
            .write_all(b"3,")
            .unwrap();
        log.keep_first(10).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n0,0\n1,1\n2,2\n");
        log.keep_first(0).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
