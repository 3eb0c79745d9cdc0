//! `cargo xtask liveness`: the liveness benchmark of `crates/liveness` over its scene families,
//! the starts spread over scoped threads, written to `docs/liveness.md` and `docs/liveness.json`.
//!
//! The report does not depend on the number of threads: every start is a pure function of
//! (seed, family, scene, start), and records are tallied in scene order.

use crate::options::{self, Options};
use crate::staged::{check_output_file, check_output_folder, StagedFiles};
use anyhow::{anyhow, bail, Context, Result};
use ds_models::{LpvDs, LpvDsParameters, StableNode, StableNodeParameters};
use liveness::{
    Benchmark, Case, Counts, Domain, End, Family, FamilyReport, FamilySettings, Method, Models,
    Placement, StartRecord, Tally, DEFAULT_METHOD, ESCAPE_RADIUS, MAX_RUNS_PER_FAMILY,
};
use serde_json::{json, Map, Value};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Usage of the command.
pub const USAGE: &str =
    "  liveness [--runs-per-family <n>] [--seed <n>] [--out <dir>] [--families <list>]
           [--threads <n>]
      Run the liveness benchmark (crates/liveness): random scenes per family, the nominal DS
      and every filter from every start, outcomes split by the sign of V(x0); writes
      <dir>/liveness.md and <dir>/liveness.json (default docs/). Families (comma-separated,
      default all): spiral, linear, lpvds, node, moving, sampled. Runs per family by default:
      spiral 300, linear 200, lpvds 200, node 4, moving 150, sampled 600 (about 8 minutes on
      2 shared cores); --runs-per-family (1 to 10000000) sets every family's. The issue's
      targets are stated for --runs-per-family 100000 (about a day on the analytic families,
      over a month on node). On node only the default filter and the geometric baselines run.
      --seed (default 12) picks the scenes; --threads (1 to 256, default: the cores) does not
      change the result.";

/// The default seed.
const DEFAULT_SEED: u64 = 12;

/// The largest `--threads`.
const MAX_THREADS: usize = 256;

/// The default runs of each family, sized so that the default run takes minutes on 2 shared
/// cores (measured at the default seed: about 0.4 s of one core per spiral start, 0.3 s linear,
/// 0.5 s LPV-DS, 1 s moving, 0.1 s sampled, 30 s Neural ODE): the closed form is about 5 us per
/// V on the spiral, 70 us on the non-normal linear DS (long horizons), the LPV-DS rollout 50 us,
/// the Neural ODE rollout 1 to 35 ms, and a stalled run lasts its whole duration.
fn default_runs(family: Family) -> usize {
    match family {
        Family::Spiral => 300,
        Family::Linear => 200,
        Family::Lpvds => 200,
        Family::Node => 4,
        Family::Moving => 150,
        Family::Sampled => 600,
    }
}

/// The filters run on `family`, in report order: all of them, but on the Neural ODE only the
/// default and the geometric baselines (every tick of a value filter integrates a Neural ODE
/// rollout, 5 to 35 ms, and the non-default value filters are measured on the other families).
fn methods(family: Family) -> Vec<Method> {
    match family {
        Family::Node => Method::ALL
            .into_iter()
            .filter(|m| *m == DEFAULT_METHOD || !m.uses_value())
            .collect(),
        _ => Method::ALL.to_vec(),
    }
}

/// What the command was asked.
struct Request {
    families: Vec<Family>,
    runs: Option<usize>,
    seed: u64,
    out: PathBuf,
    threads: usize,
}

fn parse(args: &[String]) -> Result<Request> {
    let mut request = Request {
        families: Family::ALL.to_vec(),
        runs: None,
        seed: DEFAULT_SEED,
        out: crate::workspace_root().join("docs"),
        threads: std::thread::available_parallelism().map_or(1, |n| n.get().min(MAX_THREADS)),
    };
    let mut opts = Options::new(args, USAGE);
    while let Some(flag) = opts.flag()? {
        match flag {
            "--runs-per-family" => {
                request.runs = Some(options::count(
                    flag,
                    opts.value(flag)?,
                    1..=MAX_RUNS_PER_FAMILY,
                )?)
            }
            "--seed" => request.seed = options::seed(flag, opts.value(flag)?)?,
            "--out" => request.out = opts.path(flag)?,
            "--families" => request.families = families(flag, opts.value(flag)?)?,
            "--threads" => {
                request.threads = options::count(flag, opts.value(flag)?, 1..=MAX_THREADS)?
            }
            other => return Err(opts.unknown(other)),
        }
    }
    Ok(request)
}

/// A comma-separated list of family keys, each once.
fn families(flag: &str, text: &str) -> Result<Vec<Family>> {
    let known = || {
        Family::ALL
            .iter()
            .map(|f| f.key())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out = Vec::new();
    for key in text.split(',') {
        let Some(family) = Family::from_key(key) else {
            bail!("{flag}: unknown family `{key}`; known: {}", known());
        };
        if out.contains(&family) {
            bail!("{flag}: family `{key}` given twice");
        }
        out.push(family);
    }
    Ok(out)
}

/// The command.
pub fn liveness_command(args: &[String]) -> Result<()> {
    let request = parse(args)?;
    check_output_folder(&request.out).context("--out")?;
    let (md_path, json_path) = (
        request.out.join("liveness.md"),
        request.out.join("liveness.json"),
    );
    for path in [&md_path, &json_path] {
        check_output_file(path).context("--out")?;
    }
    let command = std::iter::once("cargo xtask liveness".to_string())
        .chain(args.iter().cloned())
        .collect::<Vec<_>>()
        .join(" ");
    let started = Instant::now();
    let fixtures = Fixtures::load(&request.families)?;
    let models = fixtures.models()?;
    let mut reports = Vec::new();
    for family in &request.families {
        let runs = request.runs.unwrap_or_else(|| default_runs(*family));
        let bench = Benchmark::new(*family, runs, request.seed, models)?;
        let report = run_family(&bench, &methods(*family), request.threads, true)?;
        reports.push((*bench.settings(), runs, report));
    }
    let seconds = started.elapsed().as_secs_f64();
    let json = report_json(&reports, request.seed, &command)?;
    let md = report_markdown(&reports, request.seed, &command, seconds, &machine());
    let mut staged = StagedFiles::new();
    staged.write(&json_path, serde_json::to_string_pretty(&json)? + "\n")?;
    staged.write(&md_path, md)?;
    for file in staged.commit()? {
        eprintln!("liveness: wrote {}", file.display());
    }
    eprintln!("liveness: done in {seconds:.1} s");
    Ok(())
}

/// The learned models, loaded from `fixtures/models/` only when a learned family is asked for.
struct Fixtures {
    lpvds: Option<LpvDs<2>>,
    node: Option<StableNode<2>>,
}

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> Result<T> {
    let path = crate::workspace_root().join("fixtures/models").join(name);
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

impl Fixtures {
    fn load(families: &[Family]) -> Result<Self> {
        let learned = families
            .iter()
            .any(|f| matches!(f, Family::Lpvds | Family::Node));
        // The LPV-DS gives the learned start box (around its Gaussians' means), so it is loaded
        // for either learned family.
        let lpvds = if learned {
            Some(LpvDs::new(fixture::<LpvDsParameters<2>>(
                "lpvds_jshape.json",
            )?)?)
        } else {
            None
        };
        let node = if families.contains(&Family::Node) {
            Some(StableNode::new(fixture::<StableNodeParameters>(
                "node_jshape.json",
            )?)?)
        } else {
            None
        };
        Ok(Self { lpvds, node })
    }

    fn models(&self) -> Result<Models<'_>> {
        Ok(Models {
            lpvds: self.lpvds.as_ref(),
            node: self.node.as_ref(),
            learned_domain: learned_domain(self.lpvds.as_ref())?,
        })
    }
}

/// The start box of the learned families: the box of the LPV-DS's Gaussian means (where the
/// JShape demonstrations lie) grown by 10% on every side; unused by the analytic families.
pub fn learned_domain(lpvds: Option<&LpvDs<2>>) -> Result<Domain> {
    match lpvds {
        Some(ds) => Ok(Domain::around(&ds.parameters().means, 0.1)?),
        None => Ok(Domain::new(
            nalgebra::Vector2::repeat(-1.0),
            nalgebra::Vector2::repeat(1.0),
        )?),
    }
}

/// Runs every start of `bench` on `threads` scoped threads; records are tallied in scene order.
pub fn run_family(
    bench: &Benchmark<'_>,
    methods: &[Method],
    threads: usize,
    progress: bool,
) -> Result<FamilyReport> {
    let family = bench.settings().family;
    let items: Vec<(usize, usize)> = (0..bench.scene_count())
        .flat_map(|scene| (0..bench.starts_in(scene)).map(move |start| (scene, start)))
        .collect();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let started = Instant::now();
    let reported = AtomicUsize::new(0);
    let results: Vec<Mutex<Option<StartRecord>>> = items.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1).min(items.len().max(1)) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(scene, start)) = items.get(k) else {
                    break;
                };
                if failure.lock().map_or(true, |f| f.is_some()) {
                    break;
                }
                let record = bench
                    .scene(scene)
                    .and_then(|sc| bench.run_start(&sc, start, methods))
                    .with_context(|| {
                        format!(
                            "{family} scene {scene} start {start} (seed {})",
                            bench.seed()
                        )
                    });
                match record {
                    Ok(r) => {
                        if let Ok(mut slot) = results[k].lock() {
                            *slot = Some(r);
                        }
                    }
                    Err(e) => {
                        if let Ok(mut f) = failure.lock() {
                            f.get_or_insert(e);
                        }
                        break;
                    }
                }
                let finished = done.fetch_add(1, Ordering::Relaxed) + 1;
                // About every 10% (and the last), from one thread at a time.
                let tenth = (finished * 10) / items.len();
                if progress && reported.fetch_max(tenth, Ordering::Relaxed) < tenth {
                    eprintln!(
                        "liveness: {family}: {finished}/{} runs ({:.1} s)",
                        items.len(),
                        started.elapsed().as_secs_f64()
                    );
                }
            });
        }
    });
    if let Some(e) = failure
        .into_inner()
        .map_err(|_| anyhow!("a benchmark thread panicked"))?
    {
        return Err(e);
    }
    let mut report = FamilyReport::new(family, methods);
    let mut scene_seen = usize::MAX;
    for (k, slot) in results.into_iter().enumerate() {
        let record = slot
            .into_inner()
            .map_err(|_| anyhow!("a benchmark thread panicked"))?
            .with_context(|| format!("{family}: run {k} was not made"))?;
        if record.scene != scene_seen {
            // Scene statistics once per scene (drawn again here: a pure function, cheap).
            report.add_scene(&bench.scene(record.scene)?);
            scene_seen = record.scene;
        }
        report.add(&record);
    }
    Ok(report)
}

/// Rounds to 1e-9 so the JSON is stable and short.
fn round9(v: f64) -> f64 {
    if v.is_finite() {
        (v * 1e9).round() / 1e9
    } else {
        v
    }
}

/// A float for JSON: rounded, `null` when not finite (JSON has no infinities).
fn number(v: f64) -> Value {
    if v.is_finite() {
        json!(round9(v))
    } else {
        Value::Null
    }
}

fn counts_json(c: &Counts) -> Value {
    json!({
        "runs": c.runs,
        "reached": c.reached,
        "stalled": c.stalled,
        "timed_out": c.timed_out,
        "failed": c.failed,
        "escaped": c.escaped,
        "collided": c.collided,
        "struck": c.struck,
    })
}

/// How a run ended, in words.
fn end_text(end: &End) -> String {
    use closed_loop::RunOutcome::*;
    match end {
        End::Closed(Reached { time }) => format!("reached at {time:.2} s"),
        End::Closed(Stalled {
            distance,
            commanded_speed,
            ..
        }) => format!("stalled {distance:.4} from x*, commanded speed {commanded_speed:.3}"),
        End::Closed(TimedOut { distance }) => format!("timed out {distance:.4} from x*"),
        End::Closed(Failed { time, error }) => format!("failed at {time:.2} s: {error}"),
        End::Closed(NotFinite { time, what }) => format!("{what} not finite at {time:.2} s"),
        End::Escaped { time, distance } => {
            format!("escaped at {time:.2} s ({distance:.3e} from x*)")
        }
    }
}

fn case_json(c: &Case) -> Value {
    json!({
        "scene": c.scene,
        "start": c.start,
        "x0": [round9(c.x0.x), round9(c.x0.y)],
        "v0": number(c.value),
        "end": end_text(&c.run.end),
        "lowest_h": c.run.lowest_safety.map(round9),
        "intervening_ticks": c.run.intervening_ticks,
        "ticks": c.run.ticks,
    })
}

fn tally_json(family: Family, t: &Tally) -> Value {
    let i = &t.intervention;
    json!({
        "family": family.key(),
        "filter": t.method.key(),
        "name": t.method.name(),
        "default": t.method == DEFAULT_METHOD,
        "claims_safety": t.method.claims_safety(),
        "runs": t.all.runs,
        "reached": t.all.reached,
        "stalled": t.all.stalled,
        "timed_out": t.all.timed_out,
        "failed": t.all.failed,
        "escaped": t.all.escaped,
        "collided": t.all.collided,
        "struck": t.all.struck,
        "lowest_h": number(t.lowest_safety),
        "safe_start": counts_json(&t.safe_start),
        "unsafe_start": counts_json(&t.unsafe_start),
        "obstacles_apart": counts_json(&t.apart),
        "obstacles_apart_unsafe_start": counts_json(&t.apart_unsafe_start),
        "intervention": {
            "runs": i.runs,
            "rate": number(i.rate()),
            "runs_with_intervention": i.runs_with_intervention,
            "max_rate": number(i.max_rate),
            "mean_effort": number(i.mean_effort()),
        },
        "time_to_goal": {
            "runs": t.time_to_goal.runs,
            "mean_ratio": number(t.time_to_goal.mean()),
            "max_ratio": number(t.time_to_goal.max),
        },
        "cases": t.cases.iter().map(case_json).collect::<Vec<_>>(),
        "intervening_cases": t.intervening_cases.iter().map(case_json).collect::<Vec<_>>(),
    })
}

fn settings_json(s: &FamilySettings) -> Value {
    json!({
        "start_box": [[s.domain.min().x, s.domain.min().y], [s.domain.max().x, s.domain.max().y]],
        "length_unit": number(s.length),
        "obstacles": [s.obstacles.0, s.obstacles.1],
        "size": [number(s.size.0), number(s.size.1)],
        "gap": [number(s.gap.0), number(s.gap.1)],
        "placement": match s.placement {
            Placement::AroundAttractor => "around the attractor",
            Placement::InStartBox => "in the start box",
        },
        "start_clearance": number(s.start_clearance),
        "starts_per_scene": s.starts_per_scene,
        "eta": s.eta,
        "step": s.run.step,
        "duration": s.run.duration,
        "goal_tolerance": number(s.run.goal_tolerance),
        "stall_speed": number(s.run.stall_speed),
        "sampled": s.sampled.map(|p| json!({
            "plant_step": p.plant_step,
            "control_period": p.control_period,
            "hold": format!("{:?}", p.hold),
        })),
        "value_gain": s.value_gain,
        "safety_gain": s.safety_gain,
        "escape_radius": number(ESCAPE_RADIUS * s.length),
    })
}

/// `docs/liveness.json`: the families' scene statistics and one entry per filter and family.
fn report_json(
    reports: &[(FamilySettings, usize, FamilyReport)],
    seed: u64,
    command: &str,
) -> Result<Value> {
    let mut families = Map::new();
    let mut entries = Vec::new();
    for (settings, runs, r) in reports {
        families.insert(
            r.family.key().to_string(),
            json!({
                "runs": runs,
                "scenes": r.scenes,
                "redraws": r.redraws,
                "start_redraws": r.start_redraws,
                "safe_starts": r.safe_starts,
                "nominal_safe_starts": r.nominal_safe_starts,
                "settings": settings_json(settings),
            }),
        );
        entries.extend(r.tallies.iter().map(|t| tally_json(r.family, t)));
    }
    Ok(json!({
        "generator": "cargo xtask liveness",
        "command": command,
        "seed": seed,
        "default_filter": DEFAULT_METHOD.key(),
        "families": families,
        "entries": entries,
    }))
}

/// The CPU model and the number of cores, for the report.
fn machine() -> String {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string());
    format!("{model}, {cores} cores")
}

fn percent(part: usize, whole: usize) -> String {
    if whole == 0 {
        "-".into()
    } else {
        format!("{:.1}%", 100.0 * part as f64 / whole as f64)
    }
}

fn fraction(part: usize, whole: usize) -> String {
    if whole == 0 {
        "-".into()
    } else {
        format!("{part}/{whole} ({})", percent(part, whole))
    }
}

/// The scene generator of a family, in words, from its settings.
fn describe(s: &FamilySettings) -> String {
    let l = s.length;
    let unit = if (l - 1.0).abs() < 1e-12 {
        "L = 1 m".to_string()
    } else {
        format!("L = {:.3} mm (the start box's longest side / 6)", l * 1e3)
    };
    let ds = match s.family {
        Family::Spiral | Family::Moving | Family::Sampled => {
            "spiral DS x' = A x, A = [[-sigma, omega], [-omega, -sigma]], sigma uniform in [0.2, 1] 1/s, omega uniform in [-3, 3] rad/s; closed-form value functions"
        }
        Family::Linear => {
            "non-normal linear DS x' = A x, A = R(theta) [[-a, b], [0, -c]] R(theta)^T, a and c uniform in [0.3, 1.5] 1/s, |b| uniform in [2, 6] 1/s with a random sign, theta uniform in [0, pi); closed-form value functions"
        }
        Family::Lpvds => {
            "the LPV-DS learned on LASA JShape (fixtures/models/lpvds_jshape.json); rollout value functions (Dormand-Prince, rtol 1e-6, atol 1e-9 m)"
        }
        Family::Node => {
            "the stable Neural ODE learned on LASA JShape (fixtures/models/node_jshape.json); rollout value functions (Dormand-Prince, rtol 1e-6, atol 1e-9 m)"
        }
    };
    let placement = match s.placement {
        Placement::AroundAttractor => format!(
            "centred at a uniform angle around x*, the outer circle {:.2} L to {:.2} L from x*",
            s.gap.0 / l,
            s.gap.1 / l
        ),
        Placement::InStartBox => format!(
            "centred uniformly in the start box, kept only if the surface is at least {:.2} L from x*",
            s.gap.0 / l
        ),
    };
    let mut text = format!(
        "{ds}. {unit}. Each scene has {} to {} obstacles (uniform), each a ball, an oriented box (half diagonal = size, aspect angle in [pi/8, 3pi/8], any orientation) or a flower star (3 to 6 lobes, amplitude 10-30% of the mean radius) with probability 1/3, of size (outer radius) {:.2} L to {:.2} L, {placement}. A scene whose value functions refuse an obstacle (Assumption 3: the eta-ball around x*, eta = {} m, must be clear) is redrawn. {} starts per scene, uniform in the start box [{:.4}, {:.4}] x [{:.4}, {:.4}], redrawn within {:.2} L of an obstacle. ",
        s.obstacles.0,
        s.obstacles.1,
        s.size.0 / l,
        s.size.1 / l,
        s.eta,
        s.starts_per_scene,
        s.domain.min().x,
        s.domain.max().x,
        s.domain.min().y,
        s.domain.max().y,
        s.start_clearance / l,
    );
    if s.family == Family::Moving {
        let (a, b) = s.moving_size();
        text.push_str(&format!(
            "The first obstacle count is drawn from 1 to 5 and one of them moves: size {:.2} L to {:.2} L, it comes to rest at the point the start's nominal path reaches 0.5-1.5 s after its arrival time (0.5-2.5 s), so the nominal run collides; it gets there at constant velocity (0.2-1 L/s, any direction) or by a jump at the arrival time (from 1-2.5 L away), each with probability 1/2; motions whose obstacle comes within {:.2} L of x* or within 0.1 L of the nominal state before it rests are redrawn. The filters see it where it is at every RK4 stage (quasi-static: rebuilt around it, no predicted motion). ",
            a / l,
            b / l,
            s.gap.0 / l
        ));
    }
    match &s.sampled {
        Some(p) => text.push_str(&format!(
            "Sampled-data loop: the filter every {} s, its command held (zero-order hold), an RK4 plant at {} s; collisions are checked at every plant step. ",
            p.control_period, p.plant_step
        )),
        None => text.push_str(&format!(
            "RK4 at {} s with the filter at every stage; collisions are checked at every stage. ",
            s.run.step
        )),
    }
    text.push_str(&format!(
        "Runs last at most {} s and stop at the goal ({:.2} L from x*); a run ending without {:.3} L/s of progress over its last second is stalled, otherwise timed out; a state beyond {} L from x* ends the run as escaped (failed). alpha_V = {} 1/s, alpha_h = {} 1/s.",
        s.run.duration,
        s.run.goal_tolerance / l,
        s.run.stall_speed / l,
        ESCAPE_RADIUS,
        s.value_gain,
        s.safety_gain
    ));
    text
}

fn ratio(t: &Tally) -> String {
    if t.time_to_goal.runs == 0 {
        "-".into()
    } else {
        format!("{:.3} ({:.2})", t.time_to_goal.mean(), t.time_to_goal.max)
    }
}

fn lowest(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2e}")
    } else {
        "-".into()
    }
}

/// `docs/liveness.md`: a table per family, the generator in words, the command and machine.
fn report_markdown(
    reports: &[(FamilySettings, usize, FamilyReport)],
    seed: u64,
    command: &str,
    seconds: f64,
    machine: &str,
) -> String {
    let mut md = String::from("# Liveness benchmark\n\n");
    md.push_str(&format!(
        "Made by `{command}` (seed {seed}) in {seconds:.0} s on {machine}. The numbers come from `crates/liveness` (`cargo xtask liveness --help` for the flags); `docs/liveness.json` holds the same with the failing cases.\n\n"
    ));
    md.push_str(
        "Every start is run by the nominal DS and by each filter. *reached / stalled / timed out / failed*: how the run ended (failed: a filter error, a non-finite value, or an escape beyond the escape radius); *collided*: h < 0 at some RK4 stage (sampled loop: some plant step), whatever the end, except *struck* runs (in the JSON), where a jumping obstacle landed on the state (h < 0 at the first evaluation after the jump: no filter can prevent it); in brackets, the collisions among the runs whose scene has its obstacles apart (outer discs pairwise disjoint), where the geometric baselines' guarantees apply. *V(x0) >= 0* and *V(x0) < 0* split the starts by the certified value of the union of the obstacles at x0 (the least of their own closed-form or rollout values). *Intervention*: over the runs whose nominal future is safe (V(x0) >= 0; moving obstacles: the nominal run never meets h < 0), the fraction of ticks that were not a passthrough, and the mean total effort (sum of ||u|| dt, m). *Time / nominal*: mean (max) of the filtered time to goal over the nominal one, where both reach it. The default filter is marked (default); CBF-on-V alone is not claimed safe from V < 0 and is reported only.\n\n",
    );
    for (settings, runs, r) in reports {
        md.push_str(&format!("## {}\n\n", r.family.key()));
        md.push_str(&describe(settings));
        md.push_str(&format!(
            "\n\n{runs} runs in {} scenes ({} scenes redrawn, {} starts redrawn); {} starts with V(x0) >= 0, {} with V(x0) < 0; {} with a safe nominal future.\n\n",
            r.scenes,
            r.redraws,
            r.start_redraws,
            r.safe_starts,
            r.starts - r.safe_starts,
            r.nominal_safe_starts
        ));
        if r.tallies.len() < Method::ALL.len() {
            md.push_str("Only the default filter and the geometric baselines run on this family: every tick of a value filter integrates a rollout of the model.\n\n");
        }
        md.push_str("| filter | reached | stalled | timed out | failed (escaped) | collided (obstacles apart) | V(x0) >= 0 reached | V(x0) < 0 reached (obstacles apart) | intervention rate | mean effort | time / nominal | lowest h |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for t in &r.tallies {
            let name = if t.method == DEFAULT_METHOD {
                format!("{} (default)", t.method.name())
            } else {
                t.method.name().to_string()
            };
            let unsafe_reached = format!(
                "{} ({})",
                fraction(t.unsafe_start.reached, t.unsafe_start.runs),
                fraction(t.apart_unsafe_start.reached, t.apart_unsafe_start.runs)
            );
            md.push_str(&format!(
                "| {name} | {} | {} | {} | {} ({}) | {} ({} of {}) | {} | {} | {} | {:.4} | {} | {} |\n",
                fraction(t.all.reached, t.all.runs),
                t.all.stalled,
                t.all.timed_out,
                t.all.failed,
                t.all.escaped,
                t.all.collided,
                t.apart.collided,
                t.apart.runs,
                fraction(t.safe_start.reached, t.safe_start.runs),
                unsafe_reached,
                if t.intervention.runs == 0 {
                    "-".to_string()
                } else {
                    format!("{:.4}", t.intervention.rate())
                },
                t.intervention.mean_effort(),
                ratio(t),
                lowest(t.lowest_safety),
            ));
        }
        if let Some(t) = r.tally(DEFAULT_METHOD) {
            if !t.cases.is_empty() {
                md.push_str(&format!(
                    "\nFirst runs of the default filter that missed the goal or collided (reproduce with `Benchmark::new(Family::{:?}, runs, {seed}, models)`, `scene(k)`, `run_start(&scene, start, ..)`):\n\n",
                    r.family
                ));
                for c in &t.cases {
                    md.push_str(&format!(
                        "- scene {}, start {}: x0 = ({:.4}, {:.4}), V(x0) = {:.4}: {}\n",
                        c.scene,
                        c.start,
                        c.x0.x,
                        c.x0.y,
                        c.value,
                        end_text(&c.run.end)
                    ));
                }
            }
        }
        md.push('\n');
    }
    md
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("dsreach-liveness-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn args(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    /// A small run writes both files; every entry's counts add up, starts split into V(x0) >= 0
    /// and < 0; and the same command on one thread writes the same JSON (the report does not
    /// depend on the threads).
    #[test]
    fn a_small_run_writes_consistent_reports_independent_of_the_threads() {
        let dir = scratch("small");
        let out = |sub: &str| dir.join(sub).display().to_string();
        let base = [
            "liveness",
            "--runs-per-family",
            "3",
            "--families",
            "spiral,moving",
            "--seed",
            "5",
        ];
        let mut two = args(&base);
        two.extend(args(&["--threads", "2", "--out", &out("a")]));
        let mut one = args(&base);
        one.extend(args(&["--threads", "1", "--out", &out("b")]));
        crate::run(&two).unwrap();
        crate::run(&one).unwrap();
        let read =
            |sub: &str| std::fs::read_to_string(dir.join(sub).join("liveness.json")).unwrap();
        let (a, b) = (read("a"), read("b"));
        let strip = |s: &str| {
            let mut v: Value = serde_json::from_str(s).unwrap();
            v["command"] = Value::Null;
            v
        };
        assert_eq!(strip(&a), strip(&b));
        let doc: Value = serde_json::from_str(&a).unwrap();
        let entries = doc["entries"].as_array().unwrap();
        assert_eq!(entries.len(), 2 * Method::ALL.len());
        for e in entries {
            let n = |k: &str| e[k].as_u64().unwrap();
            assert_eq!(n("runs"), 3, "{e}");
            assert_eq!(
                n("reached") + n("stalled") + n("timed_out") + n("failed"),
                3
            );
            let split = e["safe_start"]["runs"].as_u64().unwrap()
                + e["unsafe_start"]["runs"].as_u64().unwrap();
            assert_eq!(split, 3);
            assert!(n("collided") <= 3);
        }
        let md = std::fs::read_to_string(dir.join("a").join("liveness.md")).unwrap();
        assert!(md.contains("## spiral") && md.contains("## moving"), "{md}");
        assert!(md.contains("(default)"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
