//! Atomic directory creation: write into a sibling temporary directory, rename at the end.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::error::{Error, ErrorKind, Result};
use crate::layout::MANIFEST;

/// Distinguishes several writers of one process aimed at the same destination.
static NEXT_ID: AtomicUsize = AtomicUsize::new(0);

/// A temporary directory `<final>.tmp-<pid>-<n>` next to `final_path`; removed on drop unless
/// [`Staging::commit`] renamed it into place.
#[derive(Debug)]
pub(crate) struct Staging {
    final_path: PathBuf,
    tmp: PathBuf,
    force: bool,
    committed: bool,
}

impl Staging {
    /// Creates the temporary directory (and the destination's parent). Without `force`, an
    /// existing destination is an error now, before any work is done.
    pub(crate) fn create(final_path: &Path, force: bool) -> Result<Self> {
        let Some(name) = final_path.file_name() else {
            return Err(Error::invalid(
                final_path,
                "destination must end in a directory name",
            ));
        };
        check_replaceable(final_path, force)?;
        let parent = match final_path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        let mut tmp_name = name.to_os_string();
        tmp_name.push(format!(".tmp-{}-{id}", std::process::id()));
        let tmp = parent.join(tmp_name);
        // create_dir, not create_dir_all: a leftover of the same name is an error, not reused.
        fs::create_dir(&tmp).map_err(|e| Error::io(&tmp, e))?;
        Ok(Self {
            final_path: final_path.to_path_buf(),
            tmp,
            force,
            committed: false,
        })
    }

    /// The temporary directory, where everything is written.
    pub(crate) fn path(&self) -> &Path {
        &self.tmp
    }

    /// The destination.
    pub(crate) fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// Renames the temporary directory to the destination. With `force`, an existing
    /// destination is first moved aside, then deleted once the new one is in place.
    pub(crate) fn commit(mut self) -> Result<PathBuf> {
        check_replaceable(&self.final_path, self.force)?;
        let mut old = None;
        if self.final_path.exists() {
            let mut aside = self.tmp.clone().into_os_string();
            aside.push(".old");
            let aside = PathBuf::from(aside);
            fs::rename(&self.final_path, &aside).map_err(|e| Error::io(&self.final_path, e))?;
            old = Some(aside);
        }
        if let Err(e) = fs::rename(&self.tmp, &self.final_path) {
            if let Some(aside) = &old {
                // Best effort: put the previous directory back.
                let _ = fs::rename(aside, &self.final_path);
            }
            return Err(Error::io(&self.final_path, e));
        }
        self.committed = true;
        if let Some(aside) = old {
            fs::remove_dir_all(&aside).map_err(|e| Error::io(&aside, e))?;
        }
        Ok(self.final_path.clone())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            // Nothing to report to: the writer was abandoned (error or early return).
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}

/// An existing destination may only be replaced with `force`, and only if it is a directory
/// that is empty or has a `manifest.json`: `--force` must not delete an unrelated directory
/// someone pointed the output at by mistake.
fn check_replaceable(path: &Path, force: bool) -> Result<()> {
    let Ok(meta) = fs::symlink_metadata(path) else {
        return Ok(());
    };
    if !force {
        return Err(Error::file(path, ErrorKind::AlreadyExists));
    }
    let looks_ours = meta.is_dir()
        && (path.join(MANIFEST).is_file()
            || fs::read_dir(path).is_ok_and(|mut entries| entries.next().is_none()));
    if looks_ours {
        Ok(())
    } else {
        Err(Error::invalid(
            path,
            "refusing to replace it even with --force: not an empty directory or one with a \
             manifest.json",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn dropped_staging_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("out");
        let staging = Staging::create(&dest, false).unwrap();
        fs::write(staging.path().join("x"), "1").unwrap();
        drop(staging);
        assert!(entries(dir.path()).is_empty());
    }

    #[test]
    fn commit_renames_into_place() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("nested").join("out");
        let staging = Staging::create(&dest, false).unwrap();
        assert!(staging.path().to_string_lossy().contains("out.tmp-"));
        fs::write(staging.path().join("x"), "1").unwrap();
        staging.commit().unwrap();
        assert_eq!(entries(&dir.path().join("nested")), vec!["out".to_string()]);
        assert_eq!(fs::read_to_string(dest.join("x")).unwrap(), "1");
    }

    #[test]
    fn refuses_to_replace_unrelated_directory() {
        let dir = tempfile::tempdir().unwrap();
        fs::write(dir.path().join("precious.txt"), "keep").unwrap();
        let msg = Staging::create(dir.path(), true).unwrap_err().to_string();
        assert!(msg.contains("refusing to replace"), "{msg}");
        assert!(dir.path().join("precious.txt").exists());
    }
}
