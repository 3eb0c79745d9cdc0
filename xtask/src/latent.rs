//! `cargo xtask train-latent`: train the diffeomorphic latent-space DS on a LASA shape and write
//! its weights JSON; `cargo xtask compare-lasa`: the reproduction metrics of the LPV-DS, the
//! Neural ODE and the latent-space DS on the single-pattern LASA shapes, as a markdown table.

use crate::learn::demonstrations;
use crate::options::{self, Options, Reals};
use crate::staged::{check_output_file, StagedFiles};
use anyhow::{bail, Context, Result};
use datasets::{Source, LASA_SHAPES};
use ds_learn::evaluation::{evaluate, Evaluation};
use ds_learn::{fit_latent_ds, LatentFit, LatentSettings, LpvSettings, NodeSettings};
use ds_models::latent::{MAX_COUPLING_LAYERS, MAX_FEATURES};
use nalgebra::Vector2;
use std::path::PathBuf;
use std::time::Instant;

/// Trains a latent DS on a shape, reporting progress on stderr every `report` steps (0: never);
/// returns the fit, its reproduction metrics and the training time (s).
pub fn train_latent(
    shape: &str,
    source: &Source,
    settings: &LatentSettings,
    report: usize,
) -> Result<(LatentFit, Evaluation, f64)> {
    let (demos, dt, _) =
        demonstrations(shape, source).with_context(|| format!("loading LASA {shape}"))?;
    let start = Instant::now();
    let fit = fit_latent_ds(&demos, Vector2::zeros(), settings, &mut |p| {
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
    .with_context(|| format!("training the latent DS on {shape}"))?;
    let seconds = start.elapsed().as_secs_f64();
    let evaluation = evaluate(&fit.ds, &demos, dt, 1e-3)?;
    Ok((fit, evaluation, seconds))
}

/// Usage of the commands.
pub const USAGE: &str =
    "  train-latent [--shape <LASA shape>] [--out <latent.json>] [--data-dir <dir>] [--seed <n>]
             [--iterations <1..=1000000>] [--layers <1..=32>] [--features <1..=64>]
             [--learning-rate <0 < r <= 1>]
      Train the diffeomorphic latent-space DS (coupling-layer bijection, unit-speed latent
      decay) by velocity matching and print its reproduction metrics; the JSON goes to
      stdout without --out.
  compare-lasa [--shapes <S1,S2,...>] [--data-dir <dir>]
      Fit the LPV-DS, the Neural ODE and the latent-space DS (default settings) on each
      single-pattern LASA shape (default: all 26) and print their reproduction metrics
      and fit times as a markdown table.";

/// Largest `--iterations`.
pub const MAX_ITERATIONS: usize = 1_000_000;

/// `train-latent`.
pub fn train_latent_command(args: &[String]) -> Result<()> {
    let mut shape = "JShape".to_string();
    let mut out: Option<PathBuf> = None;
    let mut source = Source::from_env();
    let mut settings = LatentSettings::default();
    let mut opts = Options::new(args, USAGE);
    while let Some(flag) = opts.flag()? {
        match flag {
            "--shape" => shape = options::lasa_shape(flag, opts.value(flag)?)?,
            "--out" => out = Some(opts.path(flag)?),
            "--data-dir" => source = source.with_data_dir(opts.path(flag)?),
            "--seed" => settings.seed = options::seed(flag, opts.value(flag)?)?,
            "--iterations" => {
                settings.iterations = options::count(flag, opts.value(flag)?, 1..=MAX_ITERATIONS)?
            }
            "--layers" => {
                settings.layers = options::count(flag, opts.value(flag)?, 1..=MAX_COUPLING_LAYERS)?
            }
            "--features" => {
                settings.features = options::count(flag, opts.value(flag)?, 1..=MAX_FEATURES)?
            }
            "--learning-rate" => {
                settings.learning_rate =
                    options::real(flag, opts.value(flag)?, Reals::PositiveAtMost(1.0))?
            }
            other => return Err(opts.unknown(other)),
        }
    }
    if let Some(path) = &out {
        check_output_file(path).context("--out")?;
    }
    source.check_data_dir()?;
    let (fit, e, seconds) = train_latent(&shape, &source, &settings, 250)?;
    eprintln!(
        "  {shape}: {} samples, {} steps in {seconds:.1} s, loss {:.3e} (from {:.3e}), velocity error {:.2} mm/s, RMSE {:.2} mm, DTW {:.2} mm, converged {}",
        fit.samples,
        settings.iterations,
        fit.loss,
        fit.initial_loss,
        e.velocity_error * 1e3,
        e.rmse * 1e3,
        e.dtw * 1e3,
        e.converged
    );
    let json = serde_json::to_string(&fit.parameters)? + "\n";
    match out {
        Some(path) => {
            let mut staged = StagedFiles::new();
            staged.write(&path, json)?;
            staged.commit()?;
            eprintln!("  wrote {}", path.display());
        }
        None => print!("{json}"),
    }
    Ok(())
}

/// The single-pattern LASA shapes (all but the four Multi_Models).
pub fn single_pattern_shapes() -> Vec<&'static str> {
    LASA_SHAPES
        .iter()
        .copied()
        .filter(|s| !s.starts_with("Multi_Models"))
        .collect()
}

fn cells(e: &Evaluation) -> String {
    format!(
        "{:.2} | {:.2} | {:.2} | {}",
        e.velocity_error * 1e3,
        e.rmse * 1e3,
        e.dtw * 1e3,
        if e.converged { "yes" } else { "no" }
    )
}

/// `compare-lasa`.
pub fn compare_lasa_command(args: &[String]) -> Result<()> {
    let mut shapes: Vec<String> = single_pattern_shapes()
        .into_iter()
        .map(str::to_string)
        .collect();
    let mut source = Source::from_env();
    let mut opts = Options::new(args, USAGE);
    while let Some(flag) = opts.flag()? {
        match flag {
            "--shapes" => {
                let text = opts.value(flag)?;
                shapes = text
                    .split(',')
                    .map(|s| options::lasa_shape(flag, s))
                    .collect::<Result<_>>()?;
                if shapes.is_empty() {
                    bail!("--shapes: no shape given");
                }
            }
            "--data-dir" => source = source.with_data_dir(opts.path(flag)?),
            other => return Err(opts.unknown(other)),
        }
    }
    source.check_data_dir()?;
    println!(
        "| Shape | LPV-DS vel. err. (mm/s) | RMSE (mm) | DTW (mm) | conv. | NODE vel. err. | RMSE | DTW | conv. | latent vel. err. | RMSE | DTW | conv. | fit LPV / NODE / latent (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for shape in &shapes {
        let (_, lpv, t_lpv) = crate::learn::fit(shape, &source, &LpvSettings::default(), false)?;
        let (_, node, t_node) =
            crate::train::train_node(shape, &source, &NodeSettings::default(), 0)?;
        let (_, latent, t_latent) = train_latent(shape, &source, &LatentSettings::default(), 0)?;
        println!(
            "| {shape} | {} | {} | {} | {t_lpv:.1} / {t_node:.1} / {t_latent:.1} |",
            cells(&lpv),
            cells(&node),
            cells(&latent)
        );
    }
    Ok(())
}
