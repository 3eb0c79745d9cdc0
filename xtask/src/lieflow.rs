//! `cargo xtask train-lieflow`: train the SE(3) LieFlow DS on CLFD skills and write its weights
//! JSON, printing the reproduction metrics per skill as a markdown table (issue 14, item 2).

use crate::options::{self, Options, Reals};
use crate::staged::{check_output_file, StagedFiles};
use anyhow::{anyhow, bail, Context, Result};
use datasets::{load_clfd, Source, CLFD_DT, CLFD_TASKS};
use ds_learn::{
    chart_trajectories, evaluate_lieflow, fit_lieflow, goal_pose, LieFlowFit, LieFlowSettings,
    PoseEvaluation,
};
use ds_models::lieflow::{MAX_LIE_FEATURES, MAX_LIE_LAYERS};
use nalgebra::Isometry3;
use std::path::PathBuf;
use std::time::Instant;

/// The goal-pose tolerance of the convergence check: position (m) and orientation (rad).
pub const CONVERGED_POSITION: f64 = 0.01;
/// See [`CONVERGED_POSITION`].
pub const CONVERGED_ORIENTATION: f64 = 0.05;

/// Usage of the command.
pub const USAGE: &str =
    "  train-lieflow [--skills <S1,S2,...>] [--out-dir <dir>] [--data-dir <dir>] [--seed <n>]
             [--iterations <1..=1000000>] [--layers <1..=32>] [--features <1..=64>]
             [--learning-rate <0 < r <= 1>] [--frequency-scale <r > 0>] [--stride <1..=1000>]
             [--slope-penalty <r >= 0>]
      Train the SE(3) LieFlow DS (coupling layers on the goal chart Log(H_o^-1 H), latent
      z_dot = -alpha z) on CLFD skills (default: pouring, bottle2shelf, platestandingtolying,
      openbox), print the reproduction metrics as a markdown table, and with --out-dir write
      <dir>/lieflow_<skill>.json (weights and the goal pose).";

/// The weights file: the goal pose H_o (translation m, unit quaternion w, x, y, z) and the
/// LieFlow parameters on its chart.
#[derive(serde::Serialize)]
struct SkillFile<'a> {
    skill: &'a str,
    goal_translation: [f64; 3],
    goal_quaternion_wxyz: [f64; 4],
    time_step: f64,
    lieflow: &'a ds_models::lieflow::LieFlowParameters,
}

/// A skill's demonstrations as poses (metres).
fn poses(skill: &str, source: &Source) -> Result<Vec<Vec<Isometry3<f64>>>> {
    let (demos, _) = load_clfd(skill, source).with_context(|| format!("loading CLFD {skill}"))?;
    Ok(demos.iter().map(|d| d.poses()).collect())
}

/// Trains on a skill, reporting progress on stderr every `report` steps (0: never); returns the
/// goal pose, the fit, its metrics and the training time (s).
pub fn train_skill(
    skill: &str,
    source: &Source,
    settings: &LieFlowSettings,
    report: usize,
) -> Result<(Isometry3<f64>, LieFlowFit, PoseEvaluation, f64)> {
    let demos = poses(skill, source)?;
    let goal = goal_pose(&demos).with_context(|| format!("the goal pose of {skill}"))?;
    let charts = chart_trajectories(&goal, &demos, CLFD_DT)
        .with_context(|| format!("the goal chart of {skill}"))?;
    let start = Instant::now();
    let fit = fit_lieflow(&charts, settings, &mut |p| {
        if report > 0 && (p.iteration.is_multiple_of(report) || p.iteration == settings.iterations)
        {
            eprintln!(
                "  {skill}: step {:>5}/{} loss {:.3e} ({:.1} s)",
                p.iteration,
                settings.iterations,
                p.loss,
                start.elapsed().as_secs_f64()
            );
        }
    })
    .with_context(|| format!("training the LieFlow DS on {skill}"))?;
    let seconds = start.elapsed().as_secs_f64();
    let evaluation = evaluate_lieflow(
        &fit.ds,
        &goal,
        &demos,
        CLFD_DT,
        CONVERGED_POSITION,
        CONVERGED_ORIENTATION,
    )?;
    Ok((goal, fit, evaluation, seconds))
}

pub fn skill(flag: &str, text: &str) -> Result<String> {
    if CLFD_TASKS.contains(&text) {
        Ok(text.to_string())
    } else {
        Err(anyhow!(
            "{flag}: unknown CLFD skill `{text}`; known: {}",
            CLFD_TASKS.join(", ")
        ))
    }
}

/// `train-lieflow`.
pub fn train_lieflow_command(args: &[String]) -> Result<()> {
    let mut skills: Vec<String> = ["pouring", "bottle2shelf", "platestandingtolying", "openbox"]
        .map(str::to_string)
        .to_vec();
    let mut out_dir: Option<PathBuf> = None;
    let mut source = Source::from_env();
    let mut settings = LieFlowSettings::default();
    let mut opts = Options::new(args, USAGE);
    while let Some(flag) = opts.flag()? {
        match flag {
            "--skills" => {
                let text = opts.value(flag)?;
                skills = text
                    .split(',')
                    .map(|s| skill(flag, s))
                    .collect::<Result<_>>()?;
                if skills.is_empty() {
                    bail!("--skills: no skill given");
                }
                if let Some((k, s)) = skills
                    .iter()
                    .enumerate()
                    .find(|(k, s)| skills[..*k].contains(s))
                {
                    bail!("--skills: `{s}` is given twice (position {})", k + 1);
                }
            }
            "--out-dir" => out_dir = Some(opts.path(flag)?),
            "--data-dir" => source = source.with_data_dir(opts.path(flag)?),
            "--seed" => settings.seed = options::seed(flag, opts.value(flag)?)?,
            "--iterations" => {
                settings.iterations = options::count(
                    flag,
                    opts.value(flag)?,
                    1..=ds_learn::MAX_TRAINING_ITERATIONS,
                )?
            }
            "--layers" => {
                settings.layers = options::count(flag, opts.value(flag)?, 1..=MAX_LIE_LAYERS)?
            }
            "--features" => {
                settings.features = options::count(flag, opts.value(flag)?, 1..=MAX_LIE_FEATURES)?
            }
            "--learning-rate" => {
                settings.learning_rate =
                    options::real(flag, opts.value(flag)?, Reals::PositiveAtMost(1.0))?
            }
            "--frequency-scale" => {
                settings.frequency_scale = options::real(flag, opts.value(flag)?, Reals::Positive)?
            }
            "--slope-penalty" => {
                settings.slope_penalty =
                    options::real(flag, opts.value(flag)?, Reals::NonNegativeAtMost(1e6))?
            }
            "--stride" => settings.stride = options::count(flag, opts.value(flag)?, 1..=1000)?,
            other => return Err(opts.unknown(other)),
        }
    }
    let targets: Vec<PathBuf> = match &out_dir {
        Some(dir) => skills
            .iter()
            .map(|s| dir.join(format!("lieflow_{s}.json")))
            .collect(),
        None => vec![],
    };
    for t in &targets {
        check_output_file(t).context("--out-dir")?;
    }
    source.check_data_dir()?;
    println!(
        "| Skill | samples | loss (from) | alpha (1/s) | L_inv | position error (mm) | orientation error (rad) | DTW (mm) | at the last sample (9.99 s): position (mm) | orientation (rad) | settled within 1 cm, 0.05 rad after (s) | fit (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut staged = StagedFiles::new();
    for (k, s) in skills.iter().enumerate() {
        let (goal, fit, e, seconds) = train_skill(s, &source, &settings, 500)?;
        println!(
            "| {s} | {} | {:.3} ({:.3}) | {:.3} | {:.2e} | {:.1} | {:.3} | {:.1} | {:.1} | {:.3} | {:.1} | {seconds:.1} |",
            fit.samples,
            fit.loss,
            fit.initial_loss,
            fit.parameters.rate,
            fit.ds.bijection().inverse_lipschitz(),
            e.position_error * 1e3,
            e.orientation_error,
            e.dtw * 1e3,
            e.end_position * 1e3,
            e.end_orientation,
            e.settling_time
        );
        if let Some(target) = targets.get(k) {
            let q = goal.rotation.into_inner();
            let file = SkillFile {
                skill: s,
                goal_translation: goal.translation.vector.into(),
                goal_quaternion_wxyz: [q.w, q.i, q.j, q.k],
                time_step: CLFD_DT,
                lieflow: &fit.parameters,
            };
            staged.write(target, serde_json::to_string(&file)? + "\n")?;
        }
    }
    for path in staged.commit()? {
        eprintln!("  wrote {}", path.display());
    }
    Ok(())
}
