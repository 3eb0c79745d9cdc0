//! Output files: their paths are checked before a command does any work, and they are written
//! under temporary names in their own folder, then renamed into place together once the work
//! succeeded, so that a failed or interrupted command leaves no half-written file.

use anyhow::{anyhow, bail, Context, Result};
use std::io::ErrorKind;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Distinguishes the temporary names of one process (tests write from several threads).
static COUNTER: AtomicUsize = AtomicUsize::new(0);

fn unique() -> String {
    format!(
        "{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

/// `path` as written by the user, or `.` for a bare file name's folder.
fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Checks that a file can be written in `dir` by creating and removing a probe file (permission
/// bits say nothing for root or read-only mounts).
fn check_writable(dir: &Path) -> Result<()> {
    let probe = dir.join(format!(".dsreach-probe-{}", unique()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(|e| anyhow!("{}: cannot write in this folder ({e})", dir.display()))?;
    std::fs::remove_file(&probe)
        .map_err(|e| anyhow!("{}: cannot remove a probe file ({e})", probe.display()))
}

/// Checks that `dir` is a folder files can be written in, or that it can be created: its nearest
/// existing ancestor is a writable folder. Nothing is created.
pub fn check_output_folder(dir: &Path) -> Result<()> {
    if dir.as_os_str().is_empty() {
        bail!("empty folder name");
    }
    let mut existing = dir;
    loop {
        match std::fs::metadata(existing) {
            Ok(m) if m.is_dir() => return check_writable(existing),
            Ok(_) => bail!(
                "{}: is not a folder{}",
                existing.display(),
                if existing == dir {
                    String::new()
                } else {
                    format!(", so {} cannot be created", dir.display())
                }
            ),
            Err(e) if matches!(e.kind(), ErrorKind::NotFound | ErrorKind::NotADirectory) => {
                match existing.parent() {
                    Some(p) if !p.as_os_str().is_empty() => existing = p,
                    // A relative path whose first component is missing: created in the current folder.
                    _ => return check_writable(Path::new(".")),
                }
            }
            Err(e) => bail!("{}: {e}", existing.display()),
        }
    }
}

/// Checks that `file` can be written: it is not a folder, and its folder exists and is writable
/// or can be created. Nothing is created.
pub fn check_output_file(file: &Path) -> Result<()> {
    if file.as_os_str().is_empty() {
        bail!("empty file name");
    }
    if file.file_name().is_none() {
        bail!("{}: names a folder, expected a file", file.display());
    }
    // A missing file is fine; an ancestor that is not a folder is reported by the folder check.
    if std::fs::metadata(file).is_ok_and(|m| m.is_dir()) {
        bail!("{}: is a folder, expected a file", file.display());
    }
    check_output_folder(folder_of(file)).with_context(|| format!("cannot write {}", file.display()))
}

/// Checks that no two of `paths` (each with the flag that names it) are the same file, compared
/// as absolute paths.
pub fn check_distinct(paths: &[(&str, &Path)]) -> Result<()> {
    let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    for (i, (flag_a, a)) in paths.iter().enumerate() {
        for (flag_b, b) in &paths[..i] {
            if absolute(a) == absolute(b) {
                bail!("{flag_a} and {flag_b} name the same file {}", a.display());
            }
        }
    }
    Ok(())
}

/// Files written under temporary names next to their targets; [`StagedFiles::commit`] renames
/// them into place, and dropping the set uncommitted removes them.
/// Folders created for the temporary files are removed again if nothing was committed.
#[derive(Default)]
pub struct StagedFiles {
    /// (temporary, target) pairs in the order they were staged.
    files: Vec<(PathBuf, PathBuf)>,
    /// Folders created for them, outermost first.
    created: Vec<PathBuf>,
}

impl StagedFiles {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// A temporary path for `target`, in its folder (created if needed) and with its extension
    /// (writers such as the PNG encoder pick the format from it). Whatever is written there becomes
    /// `target` on commit.
    pub fn path_for(&mut self, target: &Path) -> Result<PathBuf> {
        if self.files.iter().any(|(_, t)| t == target) {
            bail!("{} is written twice", target.display());
        }
        let name = target
            .file_name()
            .ok_or_else(|| anyhow!("{}: names a folder, expected a file", target.display()))?;
        let dir = folder_of(target);
        let missing: Vec<PathBuf> = dir
            .ancestors()
            .take_while(|d| !d.as_os_str().is_empty() && !d.exists())
            .map(Path::to_path_buf)
            .collect();
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        self.created.extend(missing.into_iter().rev());
        let stem = Path::new(name)
            .file_stem()
            .unwrap_or(name)
            .to_string_lossy()
            .to_string();
        let extension = Path::new(name)
            .extension()
            .map(|e| format!(".{}", e.to_string_lossy()))
            .unwrap_or_default();
        let temporary = dir.join(format!(".{stem}.partial-{}{extension}", unique()));
        self.files.push((temporary.clone(), target.to_path_buf()));
        Ok(temporary)
    }

    /// Stages `bytes` as the contents of `target`.
    pub fn write(&mut self, target: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
        let temporary = self.path_for(target)?;
        std::fs::write(&temporary, bytes).with_context(|| format!("writing {}", target.display()))
    }

    /// Renames every staged file into place, after checking that every one was written and that
    /// no target has become a folder meanwhile; returns the targets. Renames within a folder are
    /// atomic, so each target holds either its old or its new contents.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        for (temporary, target) in &self.files {
            if !temporary.is_file() {
                bail!("{} was not written", target.display());
            }
            if target.is_dir() {
                bail!("{}: is a folder, expected a file", target.display());
            }
        }
        let files = std::mem::take(&mut self.files);
        self.created.clear();
        let mut done = Vec::new();
        for (k, (temporary, target)) in files.iter().enumerate() {
            if let Err(e) = std::fs::rename(temporary, target) {
                for (rest, _) in &files[k..] {
                    let _ = std::fs::remove_file(rest);
                }
                let written: Vec<_> = done
                    .iter()
                    .map(|p: &PathBuf| p.display().to_string())
                    .collect();
                bail!(
                    "writing {}: {e} (already in place: {})",
                    target.display(),
                    if written.is_empty() {
                        "none".to_string()
                    } else {
                        written.join(", ")
                    }
                );
            }
            done.push(target.clone());
        }
        Ok(done)
    }
}

impl Drop for StagedFiles {
    fn drop(&mut self) {
        for (temporary, _) in &self.files {
            // Best effort: a temporary that was never created is fine.
            let _ = std::fs::remove_file(temporary);
        }
        for dir in self.created.iter().rev() {
            // Only empty folders go; another writer's files keep theirs.
            let _ = std::fs::remove_dir(dir);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dsreach-staged-{name}-{}", unique()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn committed_files_appear_together_and_dropped_ones_leave_nothing() {
        let dir = scratch("commit");
        let (a, b) = (dir.join("a.json"), dir.join("sub").join("b.png"));
        let mut staged = StagedFiles::new();
        staged.write(&a, "A").unwrap();
        let tmp = staged.path_for(&b).unwrap();
        assert_eq!(tmp.extension().unwrap(), "png");
        assert_eq!(tmp.parent(), b.parent());
        std::fs::write(&tmp, "B").unwrap();
        assert!(!a.exists() && !b.exists(), "nothing in place before commit");
        assert_eq!(staged.commit().unwrap(), vec![a.clone(), b.clone()]);
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "A");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "B");
        assert_eq!(names(&dir), vec!["a.json", "sub"]);
        assert_eq!(names(&dir.join("sub")), vec!["b.png"]);

        let mut dropped = StagedFiles::new();
        dropped.write(&dir.join("c.json"), "C").unwrap();
        dropped.write(&a, "new A").unwrap();
        dropped
            .write(&dir.join("new").join("deeper").join("e.json"), "E")
            .unwrap();
        assert!(dir.join("new").join("deeper").is_dir());
        drop(dropped);
        assert_eq!(
            names(&dir),
            vec!["a.json", "sub"],
            "no temporary or folder left"
        );
        assert_eq!(
            std::fs::read_to_string(&a).unwrap(),
            "A",
            "old contents kept"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_target_that_became_a_folder_blocks_every_rename() {
        let dir = scratch("blocked");
        let (a, b) = (dir.join("a.json"), dir.join("b.json"));
        let mut staged = StagedFiles::new();
        staged.write(&a, "A").unwrap();
        staged.write(&b, "B").unwrap();
        std::fs::create_dir(&b).unwrap();
        let e = staged.commit().unwrap_err().to_string();
        assert!(e.contains("b.json: is a folder"), "{e}");
        assert_eq!(names(&dir), vec!["b.json"], "neither file written");
        let mut unwritten = StagedFiles::new();
        unwritten.path_for(&a).unwrap();
        let e = unwritten.commit().unwrap_err().to_string();
        assert!(e.contains("a.json was not written"), "{e}");
        assert_eq!(names(&dir), vec!["b.json"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
