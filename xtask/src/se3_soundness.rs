//! `cargo xtask se3-soundness`: the SE(3) certificate's soundness on the committed LieFlow skills
//! (issue 14's check): for random chart states around each skill's demonstrations, V >= 0 must
//! imply that the nominal pose rollout, integrated independently (classical RK4 of the chart
//! field, positions through `GoalChart::pose`), keeps the TCP outside the sphere.

use crate::figures::skills::{load_weights, BUFFERED_RADIUS};
use crate::options::{self, Options};
use anyhow::{anyhow, bail, Context, Result};
use datasets::{load_clfd, Source, CLFD_DT};
use ds_learn::{chart_trajectories, SplitMix64};
use ds_models::{DynamicalSystem, Flow, LieFlowDs};
use geometry::Ball;
use nalgebra::{Isometry3, Vector3, Vector6};
use reach_value::{ChartSafety, ClosedFormSettings, ClosedFormValue, MinimiserKind, ValueFunction};
use se3::GoalChart;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Usage of the command.
pub const USAGE: &str =
    "  se3-soundness [--samples <1..=1000000>] [--seed <n>] [--skills <S1,...>] [--threads <n>]
                [--data-dir <dir>]
      Check the SE(3) certificate on the committed LieFlow skills: per skill, random chart
      states around its CLFD demonstrations (default 10000), the exact V (ClosedFormValue with
      ChartSafety, a sphere of radius r_buf on the nominal path) against an independent RK4
      rollout over [0, max(T(x) + 2 s, 30 s)]; prints a markdown table and fails on any false-safe state.";

/// RK4 step of the reference rollout, s.
pub const REFERENCE_STEP: f64 = 0.01;
/// The reference looks this far past the horizon, s.
pub const REFERENCE_EXTRA: f64 = 2.0;
/// The reference rollout lasts at least this long, s.
pub const REFERENCE_MINIMUM: f64 = 30.0;
/// States are drawn in the box of the demonstrations' chart states, padded by this (m, rad).
pub const PAD: (f64, f64) = (0.05, 0.2);

/// What one skill's check found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Counts {
    pub states: usize,
    /// The reference rollout enters the sphere.
    pub reference_unsafe: usize,
    /// ... and V >= 0: must be 0.
    pub false_safe: usize,
    /// The reference stays out, and V < 0 (conservative).
    pub safe_called_unsafe: usize,
    /// V was a certified bound (`MinimiserKind::Bound`).
    pub bounds: usize,
}

/// The sphere of a skill's check: on the chart flow from the first demonstration's start, at
/// 40% of the path's arc length over 30 s, radius r_buf.
pub fn sphere(ds: &LieFlowDs, goal: &Isometry3<f64>, start: &Vector6<f64>) -> Result<Ball<3>> {
    let path: Vec<Vector3<f64>> = (0..=3000)
        .map(|k| se3::chart_position(goal, &Flow::flow(ds, start, k as f64 * 0.01)))
        .collect();
    let arcs: Vec<f64> = path
        .windows(2)
        .scan(0.0, |s, w| {
            *s += (w[1] - w[0]).norm();
            Some(*s)
        })
        .collect();
    let total = *arcs.last().ok_or_else(|| anyhow!("empty path"))?;
    let k = arcs.iter().position(|&s| s >= 0.4 * total).unwrap_or(0) + 1;
    Ok(Ball::new(path[k], BUFFERED_RADIUS)?)
}

/// The lowest h of the RK4 rollout of the chart field from `x` over [0, duration], h the
/// distance of the TCP position of H_o Exp(x) (`GoalChart::pose`, not the chart-position formula
/// the certificate uses) from the sphere's surface, checked at every RK4 stage state.
pub fn reference_minimum(
    ds: &LieFlowDs,
    chart: &GoalChart,
    ball: &Ball<3>,
    x: &Vector6<f64>,
    duration: f64,
) -> Result<f64> {
    let h = |x: &Vector6<f64>| -> Result<f64> {
        let p = chart.pose(x)?.translation.vector;
        Ok((p - ball.centre()).norm() - ball.radius())
    };
    if !(duration.is_finite() && duration >= 0.0) {
        bail!("the reference duration {duration} s is not a finite non-negative time");
    }
    let dt = REFERENCE_STEP;
    let steps = (duration / dt).ceil() as usize;
    let mut state = *x;
    let mut lowest = h(&state)?;
    for _ in 0..steps {
        let k1 = ds.velocity(&state);
        let s2 = state + k1 * (dt / 2.0);
        let k2 = ds.velocity(&s2);
        let s3 = state + k2 * (dt / 2.0);
        let k3 = ds.velocity(&s3);
        let s4 = state + k3 * dt;
        let k4 = ds.velocity(&s4);
        state += (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (dt / 6.0);
        if !state.iter().all(|v| v.is_finite()) {
            bail!("the reference rollout from {x:?} is not finite");
        }
        for s in [&s2, &s3, &s4, &state] {
            lowest = lowest.min(h(s)?);
        }
    }
    Ok(lowest)
}

/// The check of one skill on `samples` states drawn with `seed`, spread over `threads` threads
/// (the result does not depend on their number); `None` when CLFD is not available.
pub fn check_skill(
    id: &str,
    source: &Source,
    samples: usize,
    seed: u64,
    threads: usize,
) -> Result<Option<(Counts, Ball<3>)>> {
    let (goal, ds) = load_weights(id)?;
    let demos = match load_clfd(id, source) {
        Ok((demos, _)) => demos,
        Err(datasets::Error::Unavailable { .. }) => return Ok(None),
        Err(e) => return Err(anyhow!(e).context(format!("CLFD {id}"))),
    };
    let poses: Vec<Vec<Isometry3<f64>>> = demos.iter().map(|d| d.poses()).collect();
    let charts = chart_trajectories(&goal, &poses, CLFD_DT)?;
    let (mut lo, mut hi) = (
        Vector6::repeat(f64::INFINITY),
        Vector6::repeat(f64::NEG_INFINITY),
    );
    for x in charts.iter().flat_map(|t| &t.positions) {
        lo = lo.inf(x);
        hi = hi.sup(x);
    }
    for k in 0..6 {
        let pad = if k < 3 { PAD.0 } else { PAD.1 };
        lo[k] -= pad;
        hi[k] += pad;
    }
    let start = charts
        .first()
        .and_then(|t| t.positions.first())
        .ok_or_else(|| anyhow!("CLFD {id} has no demonstration"))?;
    let ball = sphere(&ds, &goal, start)?;
    let chart = GoalChart::new(goal)?;
    let safety = ChartSafety::new(goal, ball)?;
    let value = ClosedFormValue::new(&ds, &safety, ClosedFormSettings::default())
        .with_context(|| format!("the value function of {id}"))?;
    let next = AtomicUsize::new(0);
    let started = Instant::now();
    let results: Vec<Result<Counts>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.max(1))
            .map(|_| {
                scope.spawn(|| -> Result<Counts> {
                    let mut counts = Counts::default();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= samples {
                            return Ok(counts);
                        }
                        let mut rng =
                            SplitMix64::new(seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
                        let x = Vector6::from_fn(|k, _| lo[k] + (hi[k] - lo[k]) * rng.uniform());
                        let s = value.evaluate(&x)?;
                        // Past the certificate's horizon, and at least REFERENCE_MINIMUM s, so that the
                        // reference does not lean on T(x) alone.
                        let duration = (s.horizon + REFERENCE_EXTRA).max(REFERENCE_MINIMUM);
                        let reference = reference_minimum(&ds, &chart, &ball, &x, duration)?;
                        counts.states += 1;
                        if s.minimiser.kind == MinimiserKind::Bound {
                            counts.bounds += 1;
                        }
                        if reference < -1e-7 {
                            counts.reference_unsafe += 1;
                            // A V that is not negative (NaN too) is a false safe.
                            if s.value.is_nan() || s.value >= 0.0 {
                                counts.false_safe += 1;
                            }
                        } else if s.value < 0.0 {
                            counts.safe_called_unsafe += 1;
                        }
                        if (i + 1).is_multiple_of(1000) {
                            eprintln!(
                                "  {id}: {} of {samples} states ({:.0} s)",
                                i + 1,
                                started.elapsed().as_secs_f64()
                            );
                        }
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| {
                w.join()
                    .unwrap_or_else(|_| Err(anyhow!("a worker panicked")))
            })
            .collect()
    });
    let mut total = Counts::default();
    for r in results {
        let c = r?;
        total.states += c.states;
        total.reference_unsafe += c.reference_unsafe;
        total.false_safe += c.false_safe;
        total.safe_called_unsafe += c.safe_called_unsafe;
        total.bounds += c.bounds;
    }
    Ok(Some((total, ball)))
}

/// `se3-soundness`.
pub fn se3_soundness_command(args: &[String]) -> Result<()> {
    let mut samples = 10_000;
    let mut seed = 1;
    let mut skills: Vec<String> = ["pouring", "bottle2shelf", "platestandingtolying", "openbox"]
        .map(str::to_string)
        .to_vec();
    let mut threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut source = Source::from_env();
    let mut opts = Options::new(args, USAGE);
    while let Some(flag) = opts.flag()? {
        match flag {
            "--samples" => samples = options::count(flag, opts.value(flag)?, 1..=1_000_000)?,
            "--seed" => seed = options::seed(flag, opts.value(flag)?)?,
            "--threads" => threads = options::count(flag, opts.value(flag)?, 1..=256)?,
            "--skills" => {
                skills = opts
                    .value(flag)?
                    .split(',')
                    .map(|s| crate::lieflow::skill(flag, s))
                    .collect::<Result<_>>()?;
                if let Some((k, s)) = skills
                    .iter()
                    .enumerate()
                    .find(|(k, s)| skills[..*k].contains(s))
                {
                    bail!("--skills: `{s}` is given twice (position {})", k + 1);
                }
            }
            "--data-dir" => source = source.with_data_dir(opts.path(flag)?),
            other => return Err(opts.unknown(other)),
        }
    }
    println!(
        "| skill | states | reference unsafe | false safe | safe called unsafe | V a bound | sphere centre (m) |\n|---|---|---|---|---|---|---|"
    );
    let mut failed = Vec::new();
    for id in &skills {
        let started = Instant::now();
        let Some((c, ball)) = check_skill(id, &source, samples, seed, threads)? else {
            bail!("CLFD {id} is not available (set DSREACH_DATA_DIR or --data-dir)");
        };
        let centre = ball.centre();
        println!(
            "| {id} | {} | {} | {} | {} | {} | ({:.3}, {:.3}, {:.3}) |",
            c.states,
            c.reference_unsafe,
            c.false_safe,
            c.safe_called_unsafe,
            c.bounds,
            centre.x,
            centre.y,
            centre.z
        );
        eprintln!("  {id}: {:.0} s", started.elapsed().as_secs_f64());
        if c.false_safe > 0 {
            failed.push(id.clone());
        }
    }
    if !failed.is_empty() {
        bail!("false-safe states on {}", failed.join(", "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    /// The check itself on every committed skill, at a size the suite affords: no false-safe
    /// state, and enough states on both sides of the reference for the check to mean something.
    #[test]
    fn the_se3_certificate_is_sound_on_every_committed_skill() {
        let source = datasets::test_data::source();
        for id in ["pouring", "bottle2shelf", "platestandingtolying", "openbox"] {
            let Some((c, _)) = super::check_skill(id, &source, 60, 3, 2).unwrap() else {
                assert!(
                    !datasets::test_data::required(),
                    "CLFD {id} is required (DSREACH_REQUIRE_DATA=1)"
                );
                eprintln!("skipped: CLFD {id} not available (set DSREACH_DATA_DIR)");
                return;
            };
            assert_eq!(c.states, 60);
            assert_eq!(c.false_safe, 0, "{id}: {c:?}");
            assert!(
                c.reference_unsafe > 0,
                "{id}: no state of the sample enters the sphere: {c:?}"
            );
        }
    }
}
