//! One module per figure or table of the paper; [`all`] lists them in output order.

mod headon;
mod main_a;
pub mod main_b;
mod main_c;
mod scenario;
mod spiral_landscape;
mod table1;

use anyhow::Result;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// What one output wrote: its files, and its numbers and parameters for `results.json`, or why
/// it was skipped (a dataset that cannot be had).
pub struct Produced {
    pub files: Vec<PathBuf>,
    pub results: Value,
    pub skipped: Option<String>,
}

/// What an output is made with: the folder it writes into and where datasets come from.
pub struct Context<'a> {
    pub out: &'a Path,
    pub source: &'a datasets::Source,
    /// Retrain learned models instead of loading the committed weights (`--retrain`).
    pub retrain: bool,
}

/// One reproducible output: an id for `--only`, the paper item it reproduces, and the function
/// that writes its files.
pub struct Output {
    pub id: &'static str,
    pub title: &'static str,
    pub make: fn(&Context<'_>) -> Result<Produced>,
}

/// Every output of `reproduce-paper`, in order.
pub fn all() -> Vec<Output> {
    vec![
        Output {
            id: "spiral-landscape",
            title: "spiral DS, closed-form V landscape with the {V = 0} contour",
            make: spiral_landscape::make,
        },
        Output {
            id: "table1",
            title: "Table I and Fig. cbf: three filters on the grazing spiral, with the gain / tail-effect sweep",
            make: table1::make,
        },
        Output {
            id: "headon",
            title: "Fig. saddle: head-on approach of a star obstacle, three methods",
            make: headon::make,
        },
        Output {
            id: "main-a",
            title: "Fig. main (a): spiral DS, nominal and filtered rollouts over V",
            make: main_a::make,
        },
        Output {
            id: "main-b",
            title: "Fig. main (b) and the Neural ODE tables: stable NODE on LASA JShape, learned V (needs the dataset)",
            make: main_b::make,
        },
        Output {
            id: "main-c",
            title: "Fig. main (c): LPV-DS learned on LASA JShape, rollout V (needs the dataset)",
            make: main_c::make,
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
        // LASA panel is skipped.
        let source = datasets::Source {
            allow_download: false,
            ..datasets::Source::from_env()
        };
        crate::reproduce_into(&dir, None, false, false, &source).unwrap();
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
