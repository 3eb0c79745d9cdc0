//! One module per figure or table of the paper; [`all`] lists them in output order.

mod headon;
mod main_a;
pub mod main_b;
mod main_c;
mod main_de;
mod reactive;
mod scenario;
mod settings;
pub mod skills;
mod spiral_landscape;
mod table1;
mod table1_search;
mod table2;

use crate::plot::{save, Figure};
use crate::staged::StagedFiles;
use anyhow::{bail, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// What one output made: its numbers and parameters for `results.json`, or why it was skipped
/// (a dataset that is not available).
pub struct Produced {
    pub results: Value,
    pub skipped: Option<String>,
}

/// What an output is made with: where datasets come from, the retrain flag, and the folder its
/// files go to. Files are staged: they appear in the folder only when [`Context::commit`] is
/// called after the output succeeded, so a failed output leaves no file behind.
pub struct Context<'a> {
    pub source: &'a datasets::Source,
    /// Retrain learned models instead of loading the committed weights (`--retrain`).
    pub retrain: bool,
    /// Print progress lines of long outputs on stderr.
    pub progress: bool,
    out: &'a Path,
    declared: &'static [&'static str],
    staged: StagedFiles,
}

impl<'a> Context<'a> {
    /// A context writing into `out` the files `declared` by the output.
    pub fn new(
        out: &'a Path,
        source: &'a datasets::Source,
        retrain: bool,
        declared: &'static [&'static str],
    ) -> Self {
        Self {
            source,
            retrain,
            progress: false,
            out,
            declared,
            staged: StagedFiles::new(),
        }
    }

    fn target(&self, name: &str) -> Result<PathBuf> {
        if !self.declared.contains(&name) {
            bail!("writes {name}, which its entry in `figures::all` does not declare");
        }
        Ok(self.out.join(name))
    }

    /// Stages the file `name` (one of the output's declared files) with `bytes`.
    pub fn write(&mut self, name: &str, bytes: impl AsRef<[u8]>) -> Result<()> {
        let target = self.target(name)?;
        self.staged.write(&target, bytes)
    }

    /// Stages `<stem>.png` and `<stem>.svg` of the figure.
    pub fn save(&mut self, figure: &Figure, stem: &str) -> Result<()> {
        let png = self.target(&format!("{stem}.png"))?;
        let svg = self.target(&format!("{stem}.svg"))?;
        let png = self.staged.path_for(&png)?;
        let svg = self.staged.path_for(&svg)?;
        save(figure, &png, &svg)
    }

    /// Moves the staged files into place; returns their paths.
    pub fn commit(self) -> Result<Vec<PathBuf>> {
        self.staged.commit()
    }
}

/// One reproducible output: an id for `--only`, the paper item it reproduces, the files it may
/// write (checked before any output runs) and the function that makes them.
pub struct Output {
    pub id: &'static str,
    pub title: &'static str,
    pub files: &'static [&'static str],
    pub make: fn(&mut Context<'_>) -> Result<Produced>,
}

/// Every output of `reproduce-paper`, in order.
pub fn all() -> Vec<Output> {
    vec![
        Output {
            id: "spiral-landscape",
            title: "spiral DS, closed-form V landscape with the {V = 0} contour",
            files: spiral_landscape::FILES,
            make: spiral_landscape::make,
        },
        Output {
            id: "table1",
            title: "Table I and Fig. cbf: three filters on the grazing spiral, with the gain / tail-effect sweep",
            files: &[
                "table1.md",
                "table1.json",
                "table1_sweep.md",
                "table1_sweep.json",
                "three_filters.png",
                "three_filters.svg",
            ],
            make: table1::make,
        },
        Output {
            id: "headon",
            title: "Fig. saddle: head-on approach of a star obstacle, three methods",
            files: &["headon.md", "headon.json", "headon.png", "headon.svg"],
            make: headon::make,
        },
        Output {
            id: "main-a",
            title: "Fig. main (a): spiral DS, nominal and filtered rollouts over V",
            files: &["main_a.png", "main_a.svg"],
            make: main_a::make,
        },
        Output {
            id: "main-b",
            title: "Fig. main (b) and the Neural ODE tables: stable NODE on LASA JShape, learned V (needs the dataset)",
            files: &[
                "main_b.png",
                "main_b.svg",
                "node_filters.md",
                // With --retrain only.
                "main_b_node.json",
                "main_b_value.json",
            ],
            make: main_b::make,
        },
        Output {
            id: "main-c",
            title: "Fig. main (c): LPV-DS learned on LASA JShape, rollout V (needs the dataset)",
            files: &["main_c.png", "main_c.svg"],
            make: main_c::make,
        },
        Output {
            id: "main-de",
            title: "Fig. main (d)-(e): latent-space DS learned on LASA JShape, latent and task space (needs the dataset)",
            files: &[
                "main_de.png",
                "main_de.svg",
                // With --retrain only.
                "main_de_latent.json",
            ],
            make: main_de::make,
        },
        Output {
            id: "table2",
            title: "Table II: reachability filter against the distance CBF on three CLFD skills, simulated FR3 (needs CLFD)",
            files: &["table2.md", "table2.json"],
            make: table2::make,
        },
        Output {
            id: "reactive",
            title: "Fig. reactive: a sphere moved into the TCP path of two CLFD skills, simulated FR3 (needs CLFD)",
            files: &["reactive.png", "reactive.svg"],
            make: reactive::make,
        },
    ]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    /// `cargo test -p xtask` fails when the committed `docs/paper/` is stale: every output is
    /// regenerated into a temporary folder and compared byte for byte, and so is results.json.
    #[test]
    fn committed_outputs_are_up_to_date() {
        crate::plot::register_fonts().unwrap();
        let committed = crate::workspace_root().join("docs").join("paper");
        let dir = std::env::temp_dir().join(format!("dsreach-fresh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // As in the repository: an output skipped for want of a dataset keeps its recorded entry.
        std::fs::copy(committed.join("results.json"), dir.join("results.json")).unwrap();
        // No network in tests: the dataset comes from DSREACH_DATA_DIR or the cache, or the
        // LASA panels are skipped, except under DSREACH_REQUIRE_DATA=1, where a missing dataset
        // fails here (`datasets::test_data`).
        let source = datasets::test_data::source();
        if datasets::test_data::required() {
            datasets::load_lasa("JShape", &source).unwrap();
            // Table II and Fig. "reactive" are skipped without CLFD: required, they must run.
            for task in ["bottle2shelf", "pouring", "platestandingtolying"] {
                datasets::load_clfd(task, &source).unwrap();
            }
        }
        crate::reproduce_into(&dir, &super::all(), None, false, false, &source).unwrap();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let file = entry.unwrap().path();
            let name = file.file_name().unwrap();
            let old = std::fs::read(committed.join(name)).unwrap_or_default();
            assert!(
                old == std::fs::read(&file).unwrap(),
                "docs/paper/{} is stale: run `cargo xtask reproduce-paper`",
                name.to_string_lossy()
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
