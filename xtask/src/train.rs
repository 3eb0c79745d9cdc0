//! `cargo xtask train-node`: train the stable Neural ODE (and its value network) on a LASA shape
//! and write the weights JSON.

use crate::learn::demonstrations;
use crate::options::{self, Options, Reals};
use crate::staged::{check_distinct, check_output_file, StagedFiles};
use anyhow::{bail, Context, Result};
use datasets::Source;
use ds_learn::evaluation::{evaluate, Evaluation};
use ds_learn::{fit_stable_node, NodeFit, NodeSettings};
use ds_models::neural::MAX_WIDTH;
use nalgebra::Vector2;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Trains a NODE on a shape, reporting progress on stderr every `report` steps (0: never).
pub fn train_node(
    shape: &str,
    source: &Source,
    settings: &NodeSettings,
    report: usize,
) -> Result<(NodeFit, Evaluation, f64)> {
    let (demos, dt, _) =
        demonstrations(shape, source).with_context(|| format!("loading LASA {shape}"))?;
    let start = Instant::now();
    let fit = fit_stable_node(&demos, Vector2::zeros(), settings, &mut |p| {
        if report > 0 && (p.iteration.is_multiple_of(report) || p.iteration == settings.iterations)
        {
            eprintln!(
                "  {shape}: step {:>5}/{} loss {:.3e} ({:.1} s)",
                p.iteration,
                settings.iterations,
                p.loss,
                start.elapsed().as_secs_f64()
            );
        }
    })
    .with_context(|| format!("training the Neural ODE on {shape}"))?;
    let seconds = start.elapsed().as_secs_f64();
    let evaluation = evaluate(&fit.ds, &demos, dt, 1e-3)?;
    Ok((fit, evaluation, seconds))
}

/// Usage of the command.
pub const USAGE: &str =
    "  train-node [--shape <LASA shape>] [--out <node.json>] [--value-out <value.json>]
             [--data-dir <dir>] [--seed <n>] [--iterations <1..=1000000>] [--hidden <1..=64>]
             [--decay-rate <1/s, > 0>] [--learning-rate <0 < r <= 1>]
      Train the stable Neural ODE (ICNN Lyapunov function) and print its reproduction
      metrics; with --value-out also the value network of panel (b) (JShape obstacle).
      Both files are written at the end, or neither; the node JSON goes to stdout without
      --out.";

/// Largest `--iterations` (about an hour on JShape on two cores).
pub const MAX_ITERATIONS: usize = 1_000_000;

/// The command.
pub fn train_node_command(args: &[String]) -> Result<()> {
    let mut shape = "JShape".to_string();
    let mut out: Option<PathBuf> = None;
    let mut value_out: Option<PathBuf> = None;
    let mut source = Source::from_env();
    let mut settings = NodeSettings::default();
    let mut opts = Options::new(args, USAGE);
    while let Some(flag) = opts.flag()? {
        match flag {
            "--shape" => shape = options::lasa_shape(flag, opts.value(flag)?)?,
            "--out" => out = Some(opts.path(flag)?),
            "--value-out" => value_out = Some(opts.path(flag)?),
            "--data-dir" => source = source.with_data_dir(opts.path(flag)?),
            "--seed" => settings.seed = options::seed(flag, opts.value(flag)?)?,
            "--iterations" => {
                settings.iterations = options::count(flag, opts.value(flag)?, 1..=MAX_ITERATIONS)?
            }
            "--hidden" => settings.hidden = options::count(flag, opts.value(flag)?, 1..=MAX_WIDTH)?,
            "--decay-rate" => {
                settings.decay_rate = options::real(flag, opts.value(flag)?, Reals::Positive)?
            }
            "--learning-rate" => {
                settings.learning_rate =
                    options::real(flag, opts.value(flag)?, Reals::PositiveAtMost(1.0))?
            }
            other => return Err(opts.unknown(other)),
        }
    }
    if value_out.is_some() && shape != "JShape" {
        bail!("--value-out trains the value network of panel (b), which uses JShape, not --shape {shape}");
    }
    let mut outputs: Vec<(&str, &Path)> = Vec::new();
    if let Some(path) = &out {
        outputs.push(("--out", path));
    }
    if let Some(path) = &value_out {
        outputs.push(("--value-out", path));
    }
    for (flag, path) in &outputs {
        check_output_file(path).context(*flag)?;
    }
    check_distinct(&outputs)?;
    source.check_data_dir()?;
    let (fit, e, seconds) = train_node(&shape, &source, &settings, 250)?;
    eprintln!(
        "  {shape}: {} samples, {} steps in {seconds:.1} s, loss {:.3e}, velocity error {:.2} mm/s, RMSE {:.2} mm, DTW {:.2} mm, converged {}",
        fit.samples,
        settings.iterations,
        fit.loss,
        e.velocity_error * 1e3,
        e.rmse * 1e3,
        e.dtw * 1e3,
        e.converged
    );
    let node_json = serde_json::to_string(&fit.parameters)? + "\n";
    let mut staged = StagedFiles::new();
    if let Some(path) = &out {
        staged.write(path, &node_json)?;
    }
    if let Some(path) = &value_out {
        let (demos, _, _) =
            demonstrations(&shape, &source).with_context(|| format!("loading LASA {shape}"))?;
        let network = crate::figures::main_b::train_value(
            &fit.ds,
            &demos,
            &ds_learn::ValueNetSettings::default(),
            true,
        )?;
        staged.write(path, serde_json::to_string(network.parameters())? + "\n")?;
    }
    for path in staged.commit()? {
        eprintln!("  wrote {}", path.display());
    }
    if out.is_none() {
        print!("{node_json}");
    }
    Ok(())
}
