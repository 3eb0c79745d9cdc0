//! `cargo xtask`: the project's automation. `reproduce-paper` regenerates the paper's figures and
//! tables from nothing into `docs/paper/` (deterministic: fixed parameters, sorted output, no
//! timestamps).

mod contour;
mod figures;
mod latent;
mod learn;
mod lieflow;
mod liveness;
mod options;
mod plot;
mod pretty;
mod se3_soundness;
mod staged;
mod thin;
mod tidy;
mod train;

#[cfg(test)]
mod bad_input;

use anyhow::{bail, Context, Result};
use options::{Options, UsageError};
use staged::{check_output_file, check_output_folder, StagedFiles};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Usage of `reproduce-paper`.
const REPRODUCE_USAGE: &str =
    "  reproduce-paper [--only <id>] [--out <dir>] [--data-dir <dir>] [--retrain]
      Regenerate the paper's figures and tables (default output: docs/paper/).
      Ids: spiral-landscape, table1, headon, main-a, main-b, main-c, main-de, table2, reactive
      (main-b, main-c and main-de need LASA, table2 and reactive CLFD: DSREACH_DATA_DIR, the
      cache, or a first-use download; without it the full run skips them with a message, and
      --only with such an id fails). table2 and reactive run the committed LieFlow skills
      (fixtures/models/lieflow_<skill>.json) on the simulated FR3. main-b loads
      the Neural ODE and value-network weights from fixtures/models/; --retrain trains
      them afresh (and writes them next to the figure). Each output's files are replaced
      only when it succeeds; the command fails if any requested output was not produced.";

/// Usage of `tidy` and `help`.
const OTHER_USAGE: &str = "  tidy
      Check the crate graph and the purity of the maths crates (ARCHITECTURE.md).
  help
      Show this text.";

/// The usage text of every command.
fn usage() -> String {
    format!(
        "usage: cargo xtask <command> [options]\n\ncommands:\n{REPRODUCE_USAGE}\n{}\n{}\n{}\n{}\n{}\n{}\n{OTHER_USAGE}",
        learn::USAGE,
        train::USAGE,
        latent::USAGE,
        lieflow::USAGE,
        se3_soundness::USAGE,
        liveness::USAGE
    )
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Err(e) = run(&args) {
        eprintln!("{}", render_error(&e));
        std::process::exit(1);
    }
}

/// An error as printed: `error: <context>: <cause>` on one line (control characters and line
/// breaks inside a message become spaces, a cause already quoted by its context is not repeated),
/// followed by the command's usage for an unknown command, option or argument.
fn render_error(e: &anyhow::Error) -> String {
    let mut line = String::from("error");
    let mut previous = String::new();
    for cause in e.chain() {
        let text = one_line(&cause.to_string());
        if text.is_empty() || previous.ends_with(&text) {
            continue;
        }
        line.push_str(": ");
        line.push_str(&text);
        previous = text;
    }
    match e.downcast_ref::<UsageError>() {
        Some(u) => format!("{line}\n\n{}", u.usage),
        None => line,
    }
}

/// `text` without ANSI escape sequences and control characters, whitespace runs collapsed.
fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // CSI sequence: ESC [ parameters, then one final byte in @..~.
            if chars.peek() == Some(&'[') {
                chars.next();
                for c in chars.by_ref() {
                    if ('@'..='~').contains(&c) {
                        break;
                    }
                }
            }
            continue;
        }
        out.push(if c.is_control() { ' ' } else { c });
    }
    out.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn run(args: &[String]) -> Result<()> {
    let Some((command, rest)) = args.split_first() else {
        println!("{}", usage());
        return Ok(());
    };
    match command.as_str() {
        "reproduce-paper" => reproduce_paper(rest),
        "fit-lpvds" => learn::fit_lpvds_command(rest),
        "train-node" => train::train_node_command(rest),
        "train-latent" => latent::train_latent_command(rest),
        "compare-lasa" => latent::compare_lasa_command(rest),
        "train-lieflow" => lieflow::train_lieflow_command(rest),
        "liveness" => liveness::liveness_command(rest),
        "se3-soundness" => se3_soundness::se3_soundness_command(rest),
        "tidy" => {
            let mut opts = Options::new(rest, OTHER_USAGE);
            if let Some(flag) = opts.flag()? {
                return Err(opts.unknown(flag));
            }
            let root = workspace_root();
            tidy::check_graph(&root)?;
            tidy::check_purity(&root)?;
            println!("tidy: crate graph and maths-crate purity OK");
            Ok(())
        }
        "help" | "--help" | "-h" => {
            println!("{}", usage());
            Ok(())
        }
        other => Err(anyhow::Error::new(UsageError {
            message: format!("unknown command `{other}`"),
            usage: usage(),
        })),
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
    let mut opts = Options::new(args, REPRODUCE_USAGE);
    while let Some(flag) = opts.flag()? {
        match flag {
            "--only" => only = Some(opts.value(flag)?.to_string()),
            "--retrain" => retrain = true,
            "--out" => out = opts.path(flag)?,
            "--data-dir" => source = source.with_data_dir(opts.path(flag)?),
            other => return Err(opts.unknown(other)),
        }
    }
    plot::register_fonts()?;
    reproduce_into(
        &out,
        &figures::all(),
        only.as_deref(),
        true,
        retrain,
        &source,
    )
}

/// The entries of an existing `results.json` (none when there is no such file).
fn recorded_results(path: &Path) -> Result<serde_json::Map<String, serde_json::Value>> {
    let bytes = match std::fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(serde_json::Map::new()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let doc: serde_json::Value = serde_json::from_slice(&bytes).with_context(|| {
        format!(
            "{} is not valid JSON (remove it to start afresh)",
            path.display()
        )
    })?;
    doc.get("outputs")
        .and_then(|o| o.as_object())
        .cloned()
        .with_context(|| {
            format!(
                "{} has no `outputs` object: not written by reproduce-paper (remove it to start afresh)",
                path.display()
            )
        })
}

/// Runs `outputs` (all, or the one with id `only`) into `out` and writes `results.json` there,
/// keeping the entries of outputs not run (or skipped) this time; entries of outputs that no
/// longer exist are dropped. Every output path, the data folder and `results.json` are checked
/// before any output runs. An output's files replace the old ones only when it succeeds, and a
/// failed output does not stop the others; the command then fails at the end, after writing what
/// succeeded. An output skipped for want of its dataset is a failure when it was asked for by
/// `only`, and a message in a full run.
pub fn reproduce_into(
    out: &Path,
    outputs: &[figures::Output],
    only: Option<&str>,
    progress: bool,
    retrain: bool,
    source: &datasets::Source,
) -> Result<()> {
    if let Some(id) = only {
        if !outputs.iter().any(|o| o.id == id) {
            let ids: Vec<_> = outputs.iter().map(|o| o.id).collect();
            bail!(
                "--only: unknown output id `{id}`; known: {}",
                ids.join(", ")
            );
        }
    }
    let selected: Vec<_> = outputs
        .iter()
        .filter(|o| only.is_none_or(|id| id == o.id))
        .collect();
    check_output_folder(out).context("--out")?;
    let results_path = out.join("results.json");
    for name in std::iter::once(&"results.json").chain(selected.iter().flat_map(|o| o.files)) {
        check_output_file(&out.join(name)).context("--out")?;
    }
    source.check_data_dir()?;
    let mut results = recorded_results(&results_path)?;
    results.retain(|id, _| outputs.iter().any(|o| o.id == id));
    let total = Instant::now();
    let mut failed: Vec<(&str, anyhow::Error)> = Vec::new();
    let mut produced = 0;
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
        let mut ctx = figures::Context::new(out, source, retrain, output.files);
        ctx.progress = progress;
        match (output.make)(&mut ctx) {
            Ok(figures::Produced {
                skipped: Some(reason),
                ..
            }) if only.is_none() => {
                // Keep what an earlier run recorded for it.
                if progress {
                    eprintln!("      skipped: {}", one_line(&reason));
                    eprintln!("      the analytical outputs are unaffected");
                }
            }
            Ok(figures::Produced {
                skipped: Some(reason),
                ..
            }) => failed.push((output.id, anyhow::anyhow!(reason))),
            Ok(figures::Produced {
                results: numbers, ..
            }) => match ctx.commit() {
                Ok(files) => {
                    produced += 1;
                    results.insert(
                        output.id.to_string(),
                        serde_json::json!({"title": output.title, "results": numbers}),
                    );
                    if progress {
                        for file in &files {
                            eprintln!("      wrote {}", file.display());
                        }
                        eprintln!("      done in {:.1} s", start.elapsed().as_secs_f64());
                    }
                }
                Err(e) => failed.push((output.id, e)),
            },
            Err(e) => failed.push((output.id, e)),
        }
        // With --only the command's error says it; a full run goes on to the next output.
        match failed.last() {
            Some((id, e)) if *id == output.id && only.is_none() => {
                eprintln!("      FAILED: {}", one_line(&format!("{e:#}")));
            }
            _ => {}
        }
    }
    if produced > 0 {
        let doc = serde_json::json!({
            "generator": "cargo xtask reproduce-paper",
            "paper": "Vats, Xia, Figueroa: A Reachability-based Safety Certificate for Dynamical System Motion Policies",
            "outputs": results,
        });
        let mut staged = StagedFiles::new();
        staged.write(&results_path, pretty::to_text(&doc))?;
        staged.commit()?;
        if progress {
            eprintln!("      wrote {}", results_path.display());
        }
    }
    if progress {
        eprintln!(
            "reproduce-paper: {produced} of {} output(s) produced in {:.1} s",
            selected.len(),
            total.elapsed().as_secs_f64()
        );
    }
    if only.is_some() {
        if let Some((id, e)) = failed.pop() {
            return Err(e.context(format!("output {id} was not produced")));
        }
    }
    if !failed.is_empty() {
        let ids: Vec<_> = failed.iter().map(|(id, _)| *id).collect();
        bail!("{} output(s) failed: {}", ids.len(), ids.join(", "));
    }
    Ok(())
}
