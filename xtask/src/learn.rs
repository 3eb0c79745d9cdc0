//! `cargo xtask fit-lpvds`: learn a certified LPV-DS on a LASA shape and write its model JSON.

use anyhow::{bail, Context, Result};
use datasets::{load_lasa, Source};
use ds_learn::evaluation::{evaluate, Evaluation};
use ds_learn::{fit_lpvds, LpvFit, LpvSettings, Stage, Trajectory};
use nalgebra::Vector2;
use std::path::PathBuf;
use std::time::Instant;

/// A shape's demonstrations as learning data (SI), its sampling interval and where it came from.
pub fn demonstrations(shape: &str, source: &Source) -> Result<(Vec<Trajectory>, f64, String)> {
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
    let (demos, dt, _) = demonstrations(shape, source)?;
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
    let evaluation = evaluate(&fit.ds, &demos, dt, 1e-3);
    Ok((fit, evaluation, seconds))
}

/// The command.
pub fn fit_lpvds_command(args: &[String]) -> Result<()> {
    let mut shape = "JShape".to_string();
    let mut out: Option<PathBuf> = None;
    let mut source = Source::from_env();
    let mut settings = LpvSettings::default();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--shape" => shape = it.next().context("--shape needs a name")?.clone(),
            "--out" => out = Some(PathBuf::from(it.next().context("--out needs a file")?)),
            "--data-dir" => {
                source = source.with_data_dir(it.next().context("--data-dir needs a folder")?)
            }
            "--seed" => settings.gmm.seed = it.next().context("--seed needs a number")?.parse()?,
            "--max-k" => {
                settings.gmm.max_components =
                    it.next().context("--max-k needs a number")?.parse()?
            }
            "--margin" => {
                settings.stability_margin = it.next().context("--margin needs a number")?.parse()?
            }
            "--direction-weight" => {
                let weight = it
                    .next()
                    .context("--direction-weight needs a number")?
                    .parse()?;
                settings.features = if weight > 0.0 {
                    ds_learn::ClusterFeatures::PositionAndDirection { weight }
                } else {
                    ds_learn::ClusterFeatures::Position
                };
            }
            other => bail!("unknown option `{other}`"),
        }
    }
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
            std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
            eprintln!("  wrote {}", path.display());
        }
        None => print!("{json}"),
    }
    Ok(())
}
