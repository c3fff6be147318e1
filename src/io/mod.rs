//! Output files. All HDF5 code lives in [`h5`]; everything else hands it
//! [`crate::observe::Section`]s.

pub mod h5;

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Temporary sibling of `path`, renamed over it once complete, so a killed run
/// never leaves a partial file at the result path.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    note_partial(&tmp);
    tmp
}

/// The temporary file written last, as a NUL-terminated path that is never
/// freed: the second-signal handler may read it at any moment.
#[cfg(unix)]
static PARTIAL: std::sync::atomic::AtomicPtr<std::ffi::c_char> =
    std::sync::atomic::AtomicPtr::new(std::ptr::null_mut());

/// Unit tests that write files hold it: the temporary file named last is
/// process-wide.
#[cfg(test)]
pub(crate) static TEMP_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn note_partial(tmp: &Path) {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        if let Ok(c) = std::ffi::CString::new(tmp.as_os_str().as_bytes()) {
            // Leaked on purpose (a few bytes per file written), see PARTIAL.
            PARTIAL.store(c.into_raw(), std::sync::atomic::Ordering::SeqCst);
        }
    }
    #[cfg(not(unix))]
    let _ = tmp;
}

/// Remove the temporary file being written, if any, for a quit at once on a
/// second signal: only an atomic load and unlink(2), both async-signal-safe.
/// A name already renamed into place or removed is simply not found.
pub fn unlink_partial() {
    #[cfg(unix)]
    {
        let p = PARTIAL.load(std::sync::atomic::Ordering::SeqCst);
        if !p.is_null() {
            // SAFETY: p came from CString::into_raw and is never freed.
            unsafe { libc::unlink(p) };
        }
    }
}

/// Where a path leads once links and `..` are resolved; for a file not made yet,
/// its resolved folder joined with its name. Two paths name one file iff these agree.
fn resolved(p: &Path) -> Option<PathBuf> {
    if let Ok(c) = std::fs::canonicalize(p) {
        return Some(c);
    }
    let name = p.file_name()?;
    let dir = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Some(std::fs::canonicalize(dir).ok()?.join(name))
}

/// Whether two paths name the same file (existing or not).
pub fn same_file(a: &Path, b: &Path) -> bool {
    matches!((resolved(a), resolved(b)), (Some(x), Some(y)) if x == y)
}

/// Refuse an output path that names one of the command's inputs (`what` says
/// which): --force overwrites earlier outputs, never what the command reads.
pub fn refuse_input_as_output(out: &Path, flag: &str, inputs: &[(&Path, &str)]) -> Result<()> {
    match inputs.iter().find(|(p, _)| same_file(out, p)) {
        Some((p, what)) => Err(Error::input(format!(
            "{}: {flag} names {what} ({}); give {flag} another path",
            out.display(),
            p.display()
        ))),
        None => Ok(()),
    }
}

/// Refuse to write over anything but a plain file: an atomic write renames a new
/// file into place, which would replace a link, device or FIFO instead of
/// writing through it.
pub fn refuse_non_regular(path: &Path) -> Result<()> {
    let Ok(m) = std::fs::symlink_metadata(path) else {
        return Ok(());
    };
    let t = m.file_type();
    let kind = if t.is_file() {
        return Ok(());
    } else if t.is_dir() {
        "a folder"
    } else if t.is_symlink() {
        "a symbolic link (give the path it points to)"
    } else {
        "a device, FIFO or socket"
    };
    Err(Error::input(format!(
        "{}: not a regular file but {kind}; flicker writes only over regular files",
        path.display()
    )))
}

/// Before a run, not after it: refuse to overwrite without --force (and anything
/// but a regular file even with it), create the output's folder, and check that a
/// file can be written there.
pub fn prepare_output(path: &Path, force: bool) -> Result<()> {
    refuse_non_regular(path)?;
    if path.exists() && !force {
        return Err(Error::input(format!(
            "{}: output exists; pass --force to overwrite or --out to choose another file",
            path.display()
        )));
    }
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(|e| {
            Error::runtime(format!(
                "{}: cannot create the output folder: {e}",
                dir.display()
            ))
        })?;
    }
    let tmp = temp_path(path);
    std::fs::write(&tmp, b"")
        .map_err(|e| Error::runtime(format!("{}: cannot write the output: {e}", path.display())))?;
    let _ = std::fs::remove_file(&tmp);
    Ok(())
}

/// fsync a file and rename it into place.
pub fn commit(tmp: &Path, path: &Path) -> Result<()> {
    let io = |e: std::io::Error| Error::runtime(format!("{}: {e}", path.display()));
    std::fs::File::open(tmp)
        .and_then(|f| f.sync_all())
        .map_err(io)?;
    std::fs::rename(tmp, path).map_err(io)?;
    if let Some(dir) = path.parent() {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// Current UTC time as ISO 8601.
pub fn now_iso8601() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let days = (secs / 86400) as i64;
    let rem = secs % 86400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Write a text file atomically (temporary name, fsync, rename).
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    refuse_non_regular(path)?;
    let tmp = temp_path(path);
    std::fs::write(&tmp, text).map_err(|e| Error::runtime(format!("{}: {e}", path.display())))?;
    commit(&tmp, path)
}

#[cfg(test)]
mod tests {
    /// What the second-signal handler removes is the temporary file named last,
    /// never the finished file it is renamed to.
    #[cfg(unix)]
    #[test]
    fn unlink_partial_removes_the_file_being_written() {
        let _one_writer = super::TEMP_LOCK.lock();
        let dir = std::env::temp_dir().join(format!("flicker-partial-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("result.h5");
        let tmp = super::temp_path(&out);
        std::fs::write(&tmp, b"half").unwrap();
        super::unlink_partial();
        assert!(!tmp.exists());
        let tmp = super::temp_path(&out);
        std::fs::write(&tmp, b"whole").unwrap();
        super::commit(&tmp, &out).unwrap();
        super::unlink_partial();
        assert_eq!(std::fs::read(&out).unwrap(), b"whole");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
