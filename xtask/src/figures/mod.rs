//! One function per figure or table of the paper; [`all`] lists them in output order.

mod spiral_landscape;

use anyhow::Result;
use std::path::{Path, PathBuf};

/// One reproducible output: an id for `--only`, a title for progress output, and the function
/// that writes its files into a directory and returns their paths.
pub struct Output {
    pub id: &'static str,
    pub title: &'static str,
    pub make: fn(&Path) -> Result<Vec<PathBuf>>,
}

/// Every output of `reproduce-paper`, in order.
pub fn all() -> Vec<Output> {
    vec![Output {
        id: "spiral-landscape",
        title: "spiral DS, closed-form V landscape with the {V = 0} contour",
        make: spiral_landscape::make,
    }]
}

/// Rounds to 1e-9 so JSON files stay small and identical across runs.
pub fn round9(v: f64) -> f64 {
    (v * 1e9).round() / 1e9
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    /// `cargo test -p xtask` fails when the committed `docs/paper/` is stale: every output is
    /// regenerated into a temporary folder and compared byte for byte.
    #[test]
    fn committed_outputs_are_up_to_date() {
        crate::plot::register_fonts().unwrap();
        let committed = crate::workspace_root().join("docs").join("paper");
        let dir = std::env::temp_dir().join(format!("dsreach-fresh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for output in super::all() {
            for file in (output.make)(&dir).unwrap() {
                let name = file.file_name().unwrap();
                let old = std::fs::read(committed.join(name)).unwrap_or_default();
                assert!(
                    old == std::fs::read(&file).unwrap(),
                    "docs/paper/{} is stale: run `cargo xtask reproduce-paper`",
                    name.to_string_lossy()
                );
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
