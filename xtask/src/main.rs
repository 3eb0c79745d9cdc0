//! `cargo xtask`: the project's automation. `reproduce-paper` regenerates the paper's figures and
//! tables from nothing into `docs/paper/` (deterministic: fixed parameters, sorted output, no
//! timestamps).

mod contour;
mod figures;
mod learn;
mod plot;
mod tidy;
mod train;

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

const USAGE: &str = "\
usage: cargo xtask <command> [options]

commands:
  reproduce-paper [--only <id>] [--out <dir>] [--data-dir <dir>] [--retrain]
      Regenerate the paper's figures and tables (default output: docs/paper/).
      Ids: spiral-landscape, table1, headon, main-a, main-b, main-c (main-b and main-c
      need LASA: DSREACH_DATA_DIR, the cache, or a first-use download). main-b loads the
      Neural ODE and value-network weights from fixtures/models/; --retrain trains them
      afresh (and writes them next to the figure).
  fit-lpvds [--shape <LASA shape>] [--out <model.json>] [--data-dir <dir>] [--seed <n>]
      Learn a certified LPV-DS on a LASA shape (default JShape) and write its model JSON
      (stdout without --out); prints K, fit time and the reproduction metrics.
  train-node [--shape <LASA shape>] [--out <node.json>] [--value-out <value.json>]
             [--data-dir <dir>] [--seed <n>] [--iterations <n>] [--hidden <n>]
             [--decay-rate <1/s>] [--learning-rate <r>]
      Train the stable Neural ODE (ICNN Lyapunov function) and print its reproduction
      metrics; with --value-out also the value network of panel (b) (JShape obstacle).
  tidy
      Check the crate graph and the purity of the maths crates (ARCHITECTURE.md).
  help
      Show this text.";

fn main() {
    if let Err(e) = run(std::env::args().skip(1).collect()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: Vec<String>) -> Result<()> {
    let Some((command, rest)) = args.split_first() else {
        println!("{USAGE}");
        return Ok(());
    };
    match command.as_str() {
        "reproduce-paper" => reproduce_paper(rest),
        "fit-lpvds" => learn::fit_lpvds_command(rest),
        "train-node" => train::train_node_command(rest),
        "tidy" => {
            let root = workspace_root();
            tidy::check_graph(&root)?;
            tidy::check_purity(&root)?;
            println!("tidy: crate graph and maths-crate purity OK");
            Ok(())
        }
        "help" | "--help" | "-h" => {
            println!("{USAGE}");
            Ok(())
        }
        other => bail!("unknown command `{other}`\n\n{USAGE}"),
    }
}

/// The workspace root (xtask lives one level below it).
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

fn reproduce_paper(args: &[String]) -> Result<()> {
    let mut only: Option<String> = None;
    let mut retrain = false;
    let mut out = workspace_root().join("docs").join("paper");
    let mut source = datasets::Source::from_env();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--only" => only = Some(it.next().context("--only needs an id")?.clone()),
            "--retrain" => retrain = true,
            "--out" => out = PathBuf::from(it.next().context("--out needs a directory")?),
            "--data-dir" => {
                source = source.with_data_dir(it.next().context("--data-dir needs a folder")?)
            }
            other => bail!("unknown option `{other}`\n\n{USAGE}"),
        }
    }
    plot::register_fonts()?;
    reproduce_into(&out, only.as_deref(), true, retrain, &source)
}

/// Runs the outputs (all, or the one with id `only`) into `out` and writes `results.json` there,
/// keeping the entries of outputs not run (or skipped) this time; entries of outputs that no
/// longer exist are dropped. An output that fails does not stop the
/// others; the command then fails at the end, after writing what succeeded.
pub fn reproduce_into(
    out: &Path,
    only: Option<&str>,
    progress: bool,
    retrain: bool,
    source: &datasets::Source,
) -> Result<()> {
    let outputs = figures::all();
    if let Some(id) = only {
        if !outputs.iter().any(|o| o.id == id) {
            let ids: Vec<_> = outputs.iter().map(|o| o.id).collect();
            bail!("unknown output id `{id}`; known: {}", ids.join(", "));
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let results_path = out.join("results.json");
    let mut results: serde_json::Map<String, serde_json::Value> = match std::fs::read(&results_path)
    {
        Ok(bytes) => serde_json::from_slice::<serde_json::Value>(&bytes)
            .ok()
            .and_then(|doc| doc.get("outputs").and_then(|o| o.as_object()).cloned())
            .unwrap_or_default(),
        _ => serde_json::Map::new(),
    };
    results.retain(|id, _| outputs.iter().any(|o| o.id == id));
    let selected: Vec<_> = outputs
        .iter()
        .filter(|o| only.is_none_or(|id| id == o.id))
        .collect();
    let total = Instant::now();
    let mut failed = Vec::new();
    for (k, output) in selected.iter().enumerate() {
        if progress {
            eprintln!(
                "[{}/{}] {}: {}",
                k + 1,
                selected.len(),
                output.id,
                output.title
            );
        }
        let start = Instant::now();
        match (output.make)(&figures::Context {
            out,
            source,
            retrain,
        }) {
            Ok(produced) if produced.skipped.is_some() => {
                // Keep what an earlier run recorded for it.
                if progress {
                    eprintln!("      skipped; the analytical outputs are unaffected");
                }
            }
            Ok(produced) => {
                results.insert(
                    output.id.to_string(),
                    serde_json::json!({"title": output.title, "results": produced.results}),
                );
                if progress {
                    for file in &produced.files {
                        eprintln!("      wrote {}", file.display());
                    }
                    eprintln!("      done in {:.1} s", start.elapsed().as_secs_f64());
                }
            }
            Err(e) => {
                eprintln!("      FAILED: {e:#}");
                failed.push(output.id);
            }
        }
    }
    let doc = serde_json::json!({
        "generator": "cargo xtask reproduce-paper",
        "paper": "Vats, Xia, Figueroa: A Reachability-based Safety Certificate for Dynamical System Motion Policies",
        "outputs": results,
    });
    std::fs::write(&results_path, serde_json::to_string_pretty(&doc)? + "\n")
        .with_context(|| format!("writing {}", results_path.display()))?;
    if progress {
        eprintln!("      wrote {}", results_path.display());
        eprintln!(
            "reproduce-paper: {} output(s) in {:.1} s",
            selected.len(),
            total.elapsed().as_secs_f64()
        );
    }
    if !failed.is_empty() {
        bail!("{} output(s) failed: {}", failed.len(), failed.join(", "));
    }
    Ok(())
}
