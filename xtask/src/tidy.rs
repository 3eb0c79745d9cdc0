//! Tidy checks of the workspace's architecture (ARCHITECTURE.md): the crate graph only points
//! down, and the maths crates stay pure.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// Each workspace crate with the workspace crates it may depend on. A new crate must be added
/// here, and to ARCHITECTURE.md, in the same change.
const ALLOWED: &[(&str, &[&str])] = &[
    ("geometry", &[]),
    ("ds-models", &[]),
    ("reach-value", &["geometry", "ds-models", "se3"]),
    ("safety-qp", &["geometry", "ds-models", "reach-value"]),
    (
        "closed-loop",
        &["geometry", "ds-models", "safety-qp", "arm", "se3"],
    ),
    ("datasets", &[]),
    ("ds-learn", &["ds-models", "se3"]),
    ("arm", &[]),
    ("se3", &[]),
    (
        "liveness",
        &[
            "geometry",
            "ds-models",
            "reach-value",
            "safety-qp",
            "closed-loop",
        ],
    ),
    // The I/O crate at the top of the graph: nothing depends on it, not even xtask.
    (
        "franka-bridge",
        &[
            "geometry",
            "ds-models",
            "reach-value",
            "safety-qp",
            "closed-loop",
            "arm",
        ],
    ),
    // The Python bindings, at the top beside franka-bridge: nothing depends on them. Not pure:
    // they reach file and network I/O through datasets (load_lasa / load_clfd) and threads
    // through reach-value's landscape (value_grid).
    (
        "dsreach-py",
        &[
            "geometry",
            "ds-models",
            "reach-value",
            "safety-qp",
            "closed-loop",
            "datasets",
            "ds-learn",
        ],
    ),
    (
        "xtask",
        &[
            "geometry",
            "ds-models",
            "reach-value",
            "safety-qp",
            "closed-loop",
            "datasets",
            "ds-learn",
            "liveness",
            "arm",
            "se3",
        ],
    ),
];

/// Crates that must do no I/O, read no clock or environment and spawn no thread, each with the
/// forbidden APIs it may use all the same (ARCHITECTURE.md, "Invariants").
const PURE: &[(&str, &[&str])] = &[
    ("geometry", &[]),
    ("ds-models", &[]),
    ("reach-value", &[]),
    ("safety-qp", &[]),
    ("closed-loop", &[]),
    ("liveness", &[]),
    ("arm", &[]),
    ("se3", &[]),
    // Scoped threads for independent, deterministically combined candidate fits.
    ("ds-learn", &["std::thread"]),
];

/// API paths a pure crate must not name.
const FORBIDDEN: &[&str] = &[
    "std::fs",
    "std::net",
    "std::env",
    "std::thread",
    "std::process",
    "Instant::now",
    "SystemTime",
    "println!",
    "eprintln!",
];

/// Checks the crate graph from `cargo metadata`.
pub fn check_graph(root: &Path) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root)
        .output()
        .context("running cargo metadata")?;
    if !out.status.success() {
        bail!(
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let packages = meta["packages"].as_array().context("no packages")?;
    let members: Vec<&str> = packages.iter().filter_map(|p| p["name"].as_str()).collect();
    for p in packages {
        let name = p["name"].as_str().context("package without name")?;
        let Some((_, allowed)) = ALLOWED.iter().find(|(n, _)| *n == name) else {
            bail!("crate `{name}` is not in the tidy table: add it here and to ARCHITECTURE.md");
        };
        for d in p["dependencies"].as_array().into_iter().flatten() {
            let dep = d["name"].as_str().unwrap_or_default();
            let dev = d["kind"].as_str() == Some("dev");
            if members.contains(&dep) && !dev && !allowed.contains(&dep) {
                bail!("`{name}` must not depend on `{dep}` (see ARCHITECTURE.md)");
            }
        }
    }
    Ok(())
}

/// Checks that the pure crates' sources name no I/O, clock, environment or thread API.
pub fn check_purity(root: &Path) -> Result<()> {
    for (krate, allowed) in PURE {
        let src = root.join("crates").join(krate).join("src");
        for file in rust_files(&src)? {
            let text = std::fs::read_to_string(&file)?;
            for api in FORBIDDEN.iter().filter(|a| !allowed.contains(a)) {
                if text.contains(api) {
                    bail!(
                        "{} uses `{api}`: maths crates do no I/O (ARCHITECTURE.md)",
                        file.display()
                    );
                }
            }
        }
    }
    Ok(())
}

fn rust_files(dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))? {
            let path = entry?.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    files.sort();
    Ok(files)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn crate_graph_points_down() {
        check_graph(&crate::workspace_root()).unwrap();
    }

    #[test]
    fn maths_crates_are_pure() {
        check_purity(&crate::workspace_root()).unwrap();
    }
}
