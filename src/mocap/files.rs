//! Where a capture's parts sit beside it on disk, by the layout of the CMU
//! database and of the bundled samples: an AMC clip's skeleton is
//! `SUBJECT.asf` beside `SUBJECT_TAKE.amc` (or the only `.asf` in its
//! folder), and a clip's labels are its `PATH.labels` sidecar. The command
//! line, the server's sample import and the tests all find them here. This
//! is the only code of the library that looks at the file system, and it
//! reads no file's bytes: its callers do.

use std::path::{Path, PathBuf};

/// Where a clip's labels sidecar would be: `PATH.labels`.
#[must_use]
pub fn sidecar_path(clip: &Path) -> PathBuf {
    let mut sidecar = clip.as_os_str().to_owned();
    sidecar.push(".labels");
    PathBuf::from(sidecar)
}

/// The skeleton of an AMC clip when none is named: the CMU sibling
/// `SUBJECT.asf` (`16_35.amc` → `16.asf`), or the only `.asf` in the folder.
#[must_use]
pub fn find_skeleton(amc: &Path) -> Option<PathBuf> {
    let dir = amc.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let stem = amc.file_stem()?.to_str()?;
    let subject = stem.split('_').next()?;
    let sibling = dir.join(format!("{subject}.asf"));
    if sibling.is_file() {
        return Some(sibling);
    }
    let mut found =
        std::fs::read_dir(dir).ok()?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("asf"))
        });
    let first = found.next()?;
    found.next().is_none().then_some(first)
}
