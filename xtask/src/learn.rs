//! `cargo xtask fit-lpvds`: learn a certified LPV-DS on a LASA shape and write its model JSON.

use crate::options::{self, Options, Reals};
use crate::staged::{check_output_file, StagedFiles};
use anyhow::{Context, Result};
use datasets::{load_lasa, Source};
use ds_learn::evaluation::{evaluate, Evaluation};
use ds_learn::{fit_lpvds, LpvFit, LpvSettings, Stage, Trajectory};
use nalgebra::Vector2;
use std::path::PathBuf;
use std::time::Instant;

/// A shape's demonstrations as learning data (SI), its sampling interval and where it came from.
pub fn demonstrations(
    shape: &str,
    source: &Source,
) -> Result<(Vec<Trajectory>, f64, String), datasets::Error> {
    let s = load_lasa(shape, source)?;
    if let datasets::Checksum::Mismatch { .. } = s.provenance.checksum {
        eprintln!(
            "warning: {} is not the known copy of {shape}",
            s.provenance.path.display()
        );
    }
    let demos = s
        .demonstrations
        .iter()
        .map(|d| Trajectory {
            positions: d.positions.clone(),
            velocities: d.velocities.clone(),
        })
        .collect();
    Ok((demos, s.dt, s.provenance.path.display().to_string()))
}

/// Fits a shape, reporting progress on stderr; returns the fit, its evaluation and the seconds
/// the fit took.
pub fn fit(
    shape: &str,
    source: &Source,
    settings: &LpvSettings,
    progress: bool,
) -> Result<(LpvFit, Evaluation, f64)> {
    let (demos, dt, _) =
        demonstrations(shape, source).with_context(|| format!("loading LASA {shape}"))?;
    let start = Instant::now();
    let fit = fit_lpvds(&demos, Vector2::zeros(), settings, &mut |stage| {
        if progress {
            let t = start.elapsed().as_secs_f64();
            match stage {
                Stage::Clustered { components } => eprintln!("  {shape}: GMM with K = {components} (BIC) at {t:.2} s"),
                Stage::Lyapunov => eprintln!("  {shape}: Lyapunov matrix P found at {t:.2} s"),
                Stage::Certified { decay_rate } => {
                    eprintln!("  {shape}: A_k found, certified with alpha_L = {decay_rate:.3} 1/s at {t:.2} s")
                }
            }
        }
    })
    .with_context(|| format!("fitting {shape}"))?;
    let seconds = start.elapsed().as_secs_f64();
    let evaluation = evaluate(&fit.ds, &demos, dt, 1e-3)?;
    Ok((fit, evaluation, seconds))
}

/// Usage of the command.
pub const USAGE: &str =
    "  fit-lpvds [--shape <LASA shape>] [--out <model.json>] [--data-dir <dir>] [--seed <n>]
            [--max-k <1..=50>] [--margin <1/s, > 0>] [--direction-weight <0..=1000>]
      Learn a certified LPV-DS on a LASA shape (default JShape) and write its model JSON
      (stdout without --out); prints K, fit time and the reproduction metrics. --max-k is
      the largest K tried, --margin the A-step's stability margin, --direction-weight the
      weight of velocity directions in the clustering (0: positions only; default: the
      better of 0.5 and 1.5).";

/// Largest `--max-k`.
pub const MAX_COMPONENTS: usize = 50;

/// Largest `--direction-weight` (far above it the scaled directions overflow the clustering;
/// already at 1000 the positions barely count).
pub const MAX_DIRECTION_WEIGHT: f64 = 1000.0;

/// The command.
pub fn fit_lpvds_command(args: &[String]) -> Result<()> {
    let mut shape = "JShape".to_string();
    let mut out: Option<PathBuf> = None;
    let mut source = Source::from_env();
    let mut settings = LpvSettings::default();
    let mut opts = Options::new(args, USAGE);
    while let Some(flag) = opts.flag()? {
        match flag {
            "--shape" => shape = options::lasa_shape(flag, opts.value(flag)?)?,
            "--out" => out = Some(opts.path(flag)?),
            "--data-dir" => source = source.with_data_dir(opts.path(flag)?),
            "--seed" => settings.gmm.seed = options::seed(flag, opts.value(flag)?)?,
            "--max-k" => {
                settings.gmm.max_components =
                    options::count(flag, opts.value(flag)?, 1..=MAX_COMPONENTS)?
            }
            "--margin" => {
                settings.stability_margin = options::real(flag, opts.value(flag)?, Reals::Positive)?
            }
            "--direction-weight" => {
                let weight = options::real(
                    flag,
                    opts.value(flag)?,
                    Reals::NonNegativeAtMost(MAX_DIRECTION_WEIGHT),
                )?;
                settings.features = if weight > 0.0 {
                    ds_learn::ClusterFeatures::PositionAndDirection { weight }
                } else {
                    ds_learn::ClusterFeatures::Position
                };
            }
            other => return Err(opts.unknown(other)),
        }
    }
    if let Some(path) = &out {
        check_output_file(path).context("--out")?;
    }
    source.check_data_dir()?;
    let (fit, e, seconds) = fit(&shape, &source, &settings, true)?;
    eprintln!(
        "  {shape}: K = {}, fit {seconds:.2} s, velocity error {:.2} mm/s, RMSE {:.2} mm, DTW {:.2} mm, converged {}",
        fit.ds.components(),
        e.velocity_error * 1e3,
        e.rmse * 1e3,
        e.dtw * 1e3,
        e.converged
    );
    let json = serde_json::to_string_pretty(fit.ds.parameters())? + "\n";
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
