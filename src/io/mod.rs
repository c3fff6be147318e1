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
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Before a run, not after it: refuse to overwrite without --force, create the
/// output's folder, and check that a file can be written there.
pub fn prepare_output(path: &Path, force: bool) -> Result<()> {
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
    let tmp = temp_path(path);
    std::fs::write(&tmp, text).map_err(|e| Error::runtime(format!("{}: {e}", path.display())))?;
    commit(&tmp, path)
}
