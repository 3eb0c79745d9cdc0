//! `cargo xtask`: the project's automation. `reproduce-paper` regenerates the paper's figures and
//! tables from nothing into `docs/paper/` (deterministic: fixed parameters, sorted output, no
//! timestamps).

mod contour;
mod figures;
mod plot;
mod tidy;

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

const USAGE: &str = "\
usage: cargo xtask <command> [options]

commands:
  reproduce-paper [--only <id>] [--out <dir>]
      Regenerate the paper's figures and tables (default output: docs/paper/).
      Ids: spiral-landscape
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
    let mut out = workspace_root().join("docs").join("paper");
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--only" => only = Some(it.next().context("--only needs an id")?.clone()),
            "--out" => out = PathBuf::from(it.next().context("--out needs a directory")?),
            other => bail!("unknown option `{other}`\n\n{USAGE}"),
        }
    }
    let outputs = figures::all();
    if let Some(id) = &only {
        if !outputs.iter().any(|o| o.id == id) {
            let ids: Vec<_> = outputs.iter().map(|o| o.id).collect();
            bail!("unknown output id `{id}`; known: {}", ids.join(", "));
        }
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    plot::register_fonts()?;
    let selected: Vec<_> = outputs
        .iter()
        .filter(|o| only.as_deref().is_none_or(|id| id == o.id))
        .collect();
    let total = Instant::now();
    for (k, output) in selected.iter().enumerate() {
        eprintln!(
            "[{}/{}] {}: {}",
            k + 1,
            selected.len(),
            output.id,
            output.title
        );
        let start = Instant::now();
        let written = (output.make)(&out).with_context(|| format!("making {}", output.id))?;
        for file in written {
            eprintln!("      wrote {}", file.display());
        }
        eprintln!("      done in {:.1} s", start.elapsed().as_secs_f64());
    }
    eprintln!(
        "reproduce-paper: {} output(s) in {:.1} s",
        selected.len(),
        total.elapsed().as_secs_f64()
    );
    Ok(())
}
