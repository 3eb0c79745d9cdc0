//! `cargo xtask train-node`: train the stable Neural ODE (and its value network) on a LASA shape
//! and write the weights JSON.

use crate::learn::demonstrations;
use anyhow::{bail, Context, Result};
use datasets::Source;
use ds_learn::evaluation::{evaluate, Evaluation};
use ds_learn::{fit_stable_node, NodeFit, NodeSettings};
use nalgebra::Vector2;
use std::path::PathBuf;
use std::time::Instant;

/// Trains a NODE on a shape, reporting progress on stderr every `report` steps (0: never).
pub fn train_node(
    shape: &str,
    source: &Source,
    settings: &NodeSettings,
    report: usize,
) -> Result<(NodeFit, Evaluation, f64)> {
    let (demos, dt, _) = demonstrations(shape, source)?;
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
    let evaluation = evaluate(&fit.ds, &demos, dt, 1e-3);
    Ok((fit, evaluation, seconds))
}

/// The command.
pub fn train_node_command(args: &[String]) -> Result<()> {
    let mut shape = "JShape".to_string();
    let mut out: Option<PathBuf> = None;
    let mut value_out: Option<PathBuf> = None;
    let mut source = Source::from_env();
    let mut settings = NodeSettings::default();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().with_context(|| format!("{name} needs a value"));
        match a.as_str() {
            "--shape" => shape = value("--shape")?.clone(),
            "--out" => out = Some(PathBuf::from(value("--out")?)),
            "--value-out" => value_out = Some(PathBuf::from(value("--value-out")?)),
            "--data-dir" => source = source.with_data_dir(value("--data-dir")?),
            "--seed" => settings.seed = value("--seed")?.parse()?,
            "--iterations" => settings.iterations = value("--iterations")?.parse()?,
            "--hidden" => settings.hidden = value("--hidden")?.parse()?,
            "--decay-rate" => settings.decay_rate = value("--decay-rate")?.parse()?,
            "--learning-rate" => settings.learning_rate = value("--learning-rate")?.parse()?,
            other => bail!("unknown option `{other}`"),
        }
    }
    if value_out.is_some() && shape != "JShape" {
        bail!("--value-out trains the value network of panel (b), which uses JShape");
    }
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
    let json = serde_json::to_string(&fit.parameters)? + "\n";
    match out {
        Some(path) => {
            std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
            eprintln!("  wrote {}", path.display());
        }
        None => print!("{json}"),
    }
    if let Some(path) = value_out {
        let (demos, _, _) = demonstrations(&shape, &source)?;
        let network = crate::figures::main_b::train_value(
            &fit.ds,
            &demos,
            &ds_learn::ValueNetSettings::default(),
            true,
        )?;
        let json = serde_json::to_string(network.parameters())? + "\n";
        std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
        eprintln!("  wrote {}", path.display());
    }
    Ok(())
}
