//! The scenario of Table I and Fig. "cbf" that the paper leaves unspecified (spiral rates, start,
//! obstacle radius and clearance, alpha_h, eta, duration, intervention threshold), chosen by a
//! grid search for the setting whose printed numbers come nearest the paper's.
//!
//! The distance is the sum of the relative errors |ours - paper| / paper over the eight numbers
//! Table I prints for CBF-on-h and modulation (intervention rate, total effort, peak correction,
//! path deviation, each for both). A setting is admissible when the nominal run grazes without
//! collision (min h > 0), both baselines keep min h > 0, and the three orderings the paper states
//! hold: CBF-on-h's intervention rate is below modulation's, its path deviation and its peak
//! correction above modulation's. The admissible settings are ranked by distance and the first
//! for which CBF-on-V intervenes exactly 0 (tried for each eta of the grid, in order) is the
//! result. Separately, the nearest setting (orderings not required) in which the baselines engage
//! as the paper describes Fig. "cbf" (CBF-on-h off at the start, modulation first) is recorded.
//!
//! Cost: one nominal, one modulation and one CBF-on-h run per alpha_h for each geometry (spiral,
//! start, obstacle, grazing time), over the longest duration; the shorter durations are prefixes
//! of those runs (same step, same integrator), and the threshold only enters the rate.

use super::scenario::{round9, run_settings};
use anyhow::{anyhow, Result};
use closed_loop::{simulate, MetricSettings, Metrics, RunSettings, Trace};
use ds_models::{DynamicalSystem, Flow, SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::Vector2;
use reach_value::{ClosedFormSettings, ClosedFormValue, Horizon};
use safety_qp::{
    CbfOnH, CbfOnHSettings, CbfOnV, CbfOnVSettings, InfeasiblePolicy, ModulationFilter,
    ModulationSettings, Nominal, TailEffect,
};
use serde_json::{json, Value};
use std::sync::OnceLock;

/// The paper's Table I, CBF-on-h then modulation: intervention rate, total effort (m), peak
/// correction (m/s), path deviation (m s).
pub const PAPER: [[f64; 4]; 2] = [[0.041, 0.288, 0.552, 0.692], [0.278, 0.300, 0.492, 0.365]];

/// The names of the four numbers of a row of [`PAPER`].
pub const NUMBER_NAMES: [&str; 4] = [
    "intervention_rate",
    "total_effort",
    "peak_correction",
    "path_deviation",
];

/// alpha_V of CBF-on-V (1/s): the figures' ([`super::settings::VALUE_GAIN`]).
pub use super::settings::VALUE_GAIN;

/// The modulation of Table I: no modulation while the flow points away from the obstacle.
pub const TABLE_TAIL_EFFECT: TailEffect = TailEffect::Unmodulated;

/// One setting of the Table I scenario: the spiral x_dot = A (x - 0) with eigenvalues
/// -sigma +- i omega, the start x0 = (r0, 0), and a ball of radius R whose surface is
/// `clearance * R` from the point the nominal run reaches at `grazing_time`, on the outer side of
/// the arc, so that the nominal trajectory grazes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scenario {
    /// sigma > 0 (1/s).
    pub decay_rate: f64,
    /// omega (rad/s).
    pub angular_rate: f64,
    /// r0: the start is (r0, 0) (m).
    pub start_radius: f64,
    /// R (m).
    pub obstacle_radius: f64,
    /// The surface's distance from the grazed point as a fraction of R.
    pub clearance: f64,
    /// When the nominal run passes the obstacle (s).
    pub grazing_time: f64,
    /// alpha_h of CBF-on-h (1/s).
    pub safety_gain: f64,
    /// eta of V's horizon (m); enters CBF-on-V only.
    pub eta: f64,
    /// Simulated time (s); RK4 at 0.01 s.
    pub duration: f64,
    /// eps of the intervention rate (m/s).
    pub intervention_threshold: f64,
}

impl Scenario {
    /// The setting Table I used before the search (kept as the variant of `table1_sweep.md`): a
    /// fast spiral (|f| about 3 m/s where it grazes), alpha_h = 1, eps = 1e-6.
    pub const FAST: Scenario = Scenario {
        decay_rate: 0.5,
        angular_rate: 2.0,
        start_radius: 2.5,
        obstacle_radius: 0.3,
        clearance: 0.03,
        grazing_time: 1.0,
        safety_gain: 1.0,
        eta: 0.01,
        duration: 12.0,
        intervention_threshold: 1e-6,
    };

    /// The spiral's settings.
    pub fn spiral_settings(&self) -> SpiralSettings {
        SpiralSettings::default()
            .with_decay_rate(self.decay_rate)
            .with_angular_rate(self.angular_rate)
            .with_attractor(Vector2::zeros())
    }

    /// The spiral DS.
    pub fn spiral(&self) -> Result<SpiralDs> {
        Ok(SpiralDs::new(self.spiral_settings())?)
    }

    /// x0.
    pub fn start(&self) -> Vector2<f64> {
        Vector2::new(self.start_radius, 0.0)
    }

    /// The obstacle the nominal run from x0 grazes at `grazing_time`.
    pub fn obstacle(&self, ds: &SpiralDs) -> Result<Ball<2>> {
        let p = ds.flow(&self.start(), self.grazing_time);
        let v = ds.velocity(&p);
        let mut n = Vector2::new(-v.y, v.x).normalize();
        if n.dot(&p) < 0.0 {
            n = -n;
        }
        let r = self.obstacle_radius;
        Ok(Ball::new(p + n * (r * (1.0 + self.clearance)), r)?)
    }

    /// Step, duration and goal tolerance of the runs.
    pub fn run_settings(&self) -> RunSettings {
        run_settings(self.duration)
    }

    /// The metrics' settings.
    pub fn metric_settings(&self) -> MetricSettings {
        MetricSettings::default()
            .with_intervention_threshold(self.intervention_threshold)
            .with_boundary_band(0.1)
    }

    /// The value function of CBF-on-V.
    pub fn value(
        &self,
        ds: &SpiralDs,
        ball: Ball<2>,
    ) -> Result<ClosedFormValue<SpiralDs, Ball<2>>> {
        let settings =
            ClosedFormSettings::default().with_horizon(Horizon::default().with_eta(self.eta));
        Ok(ClosedFormValue::new(ds.clone(), ball, settings)?)
    }

    /// CBF-on-h with this setting's gain.
    pub fn cbf_on_h<'a>(
        &self,
        ds: &'a SpiralDs,
        ball: Ball<2>,
    ) -> Result<CbfOnH<&'a SpiralDs, Ball<2>>> {
        Ok(CbfOnH::new(
            ds,
            ball,
            CbfOnHSettings::default().with_safety_gain(self.safety_gain),
        )?)
    }

    /// CBF-on-V alone (alpha_V = [`VALUE_GAIN`], priority fallback) on `value`.
    pub fn cbf_on_v<'a>(
        &self,
        ds: &'a SpiralDs,
        value: &'a ClosedFormValue<SpiralDs, Ball<2>>,
        ball: Ball<2>,
    ) -> Result<CbfOnV<&'a SpiralDs, &'a ClosedFormValue<SpiralDs, Ball<2>>, Ball<2>>> {
        Ok(CbfOnV::new(
            ds,
            value,
            ball,
            CbfOnVSettings::default()
                .with_value_gain(VALUE_GAIN)
                .with_infeasible(InfeasiblePolicy::Priority),
        )?)
    }

    /// The setting as JSON (units in the keys).
    pub fn json(&self) -> Value {
        json!({
            "decay_rate_sigma_per_s": self.decay_rate,
            "angular_rate_omega_rad_per_s": self.angular_rate,
            "start_radius_m": self.start_radius,
            "obstacle_radius_m": self.obstacle_radius,
            "clearance_fraction_of_radius": self.clearance,
            "grazing_time_s": self.grazing_time,
            "safety_gain_alpha_h_per_s": self.safety_gain,
            "eta_m": self.eta,
            "duration_s": self.duration,
            "intervention_threshold_m_per_s": self.intervention_threshold,
        })
    }
}

/// The values the search tries for each parameter of [`Scenario`].
pub struct SearchGrid {
    pub decay_rate: &'static [f64],
    pub angular_rate: &'static [f64],
    pub start_radius: &'static [f64],
    pub obstacle_radius: &'static [f64],
    pub clearance: &'static [f64],
    pub grazing_time: &'static [f64],
    pub safety_gain: &'static [f64],
    /// Tried in order on the ranked settings until CBF-on-V intervenes exactly 0.
    pub eta: &'static [f64],
    pub duration: &'static [f64],
    pub intervention_threshold: &'static [f64],
}

impl SearchGrid {
    /// The number of settings (eta not counted: it does not enter the eight numbers).
    pub fn settings(&self) -> usize {
        self.geometries()
            * self.safety_gain.len()
            * self.duration.len()
            * self.intervention_threshold.len()
    }

    fn geometries(&self) -> usize {
        self.decay_rate.len()
            * self.angular_rate.len()
            * self.start_radius.len()
            * self.obstacle_radius.len()
            * self.clearance.len()
            * self.grazing_time.len()
    }

    /// The grid as JSON.
    pub fn json(&self) -> Value {
        json!({
            "decay_rate_sigma_per_s": self.decay_rate,
            "angular_rate_omega_rad_per_s": self.angular_rate,
            "start_radius_m": self.start_radius,
            "obstacle_radius_m": self.obstacle_radius,
            "clearance_fraction_of_radius": self.clearance,
            "grazing_time_s": self.grazing_time,
            "safety_gain_alpha_h_per_s": self.safety_gain,
            "eta_m": self.eta,
            "duration_s": self.duration,
            "intervention_threshold_m_per_s": self.intervention_threshold,
            "settings": self.settings(),
        })
    }
}

/// The grid of Table I's search: a coarse spread of each parameter, with the values near the
/// paper's numbers (sigma 0.5, omega 0.6, r0 0.75, R 0.075, t 0.4, alpha_h 0.25, 25 s, 2e-3)
/// added after coarser runs of the same search. 648 geometries, 23 328 settings.
pub const GRID: SearchGrid = SearchGrid {
    decay_rate: &[0.25, 0.5, 1.0],
    angular_rate: &[0.3, 0.6, 1.0, 2.0],
    start_radius: &[0.75, 1.0, 2.5],
    obstacle_radius: &[0.05, 0.075, 0.3],
    clearance: &[0.03, 0.1],
    grazing_time: &[0.4, 1.0, 2.0],
    safety_gain: &[0.25, 0.5, 1.0, 4.0],
    eta: &[0.01, 0.05],
    duration: &[12.0, 20.0, 25.0],
    intervention_threshold: &[1e-6, 1e-3, 2e-3],
};

/// The eight numbers of a setting: CBF-on-h then modulation, as [`PAPER`].
pub fn numbers(on_h: &Metrics, modulation: &Metrics) -> [[f64; 4]; 2] {
    let row = |m: &Metrics| {
        [
            m.intervention_rate,
            m.total_effort,
            m.peak_correction,
            m.path_deviation,
        ]
    };
    [row(on_h), row(modulation)]
}

/// Sum over the eight numbers of |ours - paper| / paper.
pub fn distance(ours: &[[f64; 4]; 2]) -> f64 {
    ours.iter()
        .flatten()
        .zip(PAPER.iter().flatten())
        .map(|(o, p)| (o - p).abs() / p)
        .sum()
}

/// Whether the paper's three orderings hold: CBF-on-h rate < modulation rate, CBF-on-h
/// deviation > modulation deviation, CBF-on-h peak > modulation peak.
pub fn orderings_hold(ours: &[[f64; 4]; 2]) -> bool {
    let [h, m] = ours;
    h[0] < m[0] && h[3] > m[3] && h[2] > m[2]
}

/// A ranked setting.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub scenario: Scenario,
    pub numbers: [[f64; 4]; 2],
    pub distance: f64,
}

impl Candidate {
    fn json(&self) -> Value {
        let row = |r: &[f64; 4]| -> Value {
            NUMBER_NAMES
                .iter()
                .zip(r)
                .map(|(k, v)| (k.to_string(), json!(round9(*v))))
                .collect::<serde_json::Map<String, Value>>()
                .into()
        };
        json!({
            "setting": self.scenario.json(),
            "cbf_on_h": row(&self.numbers[0]),
            "modulation": row(&self.numbers[1]),
            "distance": round9(self.distance),
        })
    }
}

/// What the search found.
pub struct SearchResult {
    /// The nearest admissible setting for which CBF-on-V intervenes exactly 0.
    pub best: Candidate,
    /// The admissible settings nearest the paper, best first (at most [`KEPT`]).
    pub ranked: Vec<Candidate>,
    /// The nearest setting (orderings not required) in which CBF-on-h is off at the start and
    /// modulation engages before it, as the paper describes Fig. "cbf"
    /// ([`engages_as_the_paper_says`]).
    pub described: Option<Candidate>,
    /// Settings evaluated and admissible.
    pub evaluated: usize,
    pub admissible: usize,
    /// Ranked settings passed over because CBF-on-V intervened for every eta.
    pub rejected_for_cbf_on_v: usize,
}

/// How many of the nearest settings the search keeps (and may try CBF-on-V on).
pub const KEPT: usize = 50;

/// The first `duration / step + 1` samples of `trace`: the samples of the same run with that
/// duration. Only the samples are kept (the outcome and the counters, which `Metrics::of` reads
/// for the goal time only, are the full run's).
fn prefix(trace: &Trace<2>, duration: f64, step: f64) -> Trace<2> {
    let n = ((duration / step).round() as usize + 1).min(trace.samples.len());
    Trace {
        samples: trace.samples[..n].to_vec(),
        outcome: trace.outcome.clone(),
        infeasible_ticks: trace.infeasible_ticks,
        lowest_safety: trace.lowest_safety,
    }
}

/// Fig. "cbf" as the paper describes it: CBF-on-h is off at the start (it fires as the trajectory
/// passes the obstacle) and modulation engages before it (from afar).
pub fn engages_as_the_paper_says(on_h: &Trace<2>, modulation: &Trace<2>, eps: f64) -> bool {
    match (
        on_h.first_intervention(eps),
        modulation.first_intervention(eps),
    ) {
        (Some(h), Some(m)) => h > 0.0 && m < h,
        _ => false,
    }
}

/// The intervention rate of CBF-on-V in `scenario` (the metric settings' threshold).
pub fn cbf_on_v_rate(scenario: &Scenario) -> Result<f64> {
    let ds = scenario.spiral()?;
    let ball = scenario.obstacle(&ds)?;
    let settings = scenario.run_settings();
    let x0 = scenario.start();
    let nominal = simulate(&ds, &Nominal::new(&ds, ball), x0, &settings)?;
    let value = scenario.value(&ds, ball)?;
    let on_v = scenario.cbf_on_v(&ds, &value, ball)?;
    let trace = simulate(&ds, &on_v, x0, &settings)?;
    Ok(Metrics::of(&trace, &nominal, &scenario.metric_settings()).intervention_rate)
}

/// The search over [`GRID`], run once per process (Table I, its figure and the tests share it);
/// `progress` applies to the first call.
pub fn searched(progress: bool) -> Result<&'static SearchResult> {
    static FOUND: OnceLock<Result<SearchResult, String>> = OnceLock::new();
    FOUND
        .get_or_init(|| search(&GRID, progress).map_err(|e| format!("{e:#}")))
        .as_ref()
        .map_err(|e| anyhow!("{e}"))
}

/// Runs the search over `grid`; with `progress`, a line on stderr every tenth of the geometries.
pub fn search(grid: &SearchGrid, progress: bool) -> Result<SearchResult> {
    let longest = grid.duration.iter().copied().fold(0.0, f64::max);
    let step = run_settings(longest).step;
    let total = grid.geometries();
    let mut ranked: Vec<Candidate> = Vec::new();
    let mut described: Vec<Candidate> = Vec::new();
    let (mut evaluated, mut admissible, mut done) = (0, 0, 0);
    for &decay_rate in grid.decay_rate {
        for &angular_rate in grid.angular_rate {
            for &start_radius in grid.start_radius {
                for &obstacle_radius in grid.obstacle_radius {
                    for &clearance in grid.clearance {
                        for &grazing_time in grid.grazing_time {
                            let geometry = Scenario {
                                decay_rate,
                                angular_rate,
                                start_radius,
                                obstacle_radius,
                                clearance,
                                grazing_time,
                                safety_gain: grid.safety_gain[0],
                                eta: grid.eta[0],
                                duration: longest,
                                intervention_threshold: grid.intervention_threshold[0],
                            };
                            let counts = evaluate_geometry(
                                grid,
                                geometry,
                                step,
                                &mut ranked,
                                &mut described,
                            )?;
                            evaluated += counts.0;
                            admissible += counts.1;
                            done += 1;
                            if progress && (done * 10 / total != (done - 1) * 10 / total) {
                                eprintln!(
                                    "      table1 search: {done}/{total} geometries, {evaluated} settings, nearest distance {}",
                                    ranked
                                        .first()
                                        .map_or("none yet".into(), |c| format!("{:.3}", c.distance))
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    for (rejected, candidate) in ranked.iter().enumerate() {
        for &eta in grid.eta {
            let scenario = Scenario {
                eta,
                ..candidate.scenario
            };
            if cbf_on_v_rate(&scenario)? == 0.0 {
                return Ok(SearchResult {
                    best: Candidate {
                        scenario,
                        ..candidate.clone()
                    },
                    ranked: ranked.clone(),
                    described: described.first().cloned(),
                    evaluated,
                    admissible,
                    rejected_for_cbf_on_v: rejected,
                });
            }
        }
    }
    Err(anyhow!(
        "Table I search: none of the {} nearest of {admissible} admissible settings has CBF-on-V at 0 interventions",
        ranked.len()
    ))
}

/// Inserts `candidate` into `ranked` (nearest first, at most [`KEPT`]); the first setting in grid
/// order wins a tie.
fn keep_nearest(ranked: &mut Vec<Candidate>, candidate: Candidate) {
    let at = ranked.partition_point(|c| c.distance <= candidate.distance);
    if at < KEPT {
        ranked.insert(at, candidate);
        ranked.truncate(KEPT);
    }
}

/// Evaluates every gain, duration and threshold of one geometry: the admissible settings into
/// `ranked`, those whose baselines engage as the paper describes Fig. "cbf" into `described`;
/// returns the settings evaluated and admissible.
fn evaluate_geometry(
    grid: &SearchGrid,
    geometry: Scenario,
    step: f64,
    ranked: &mut Vec<Candidate>,
    described: &mut Vec<Candidate>,
) -> Result<(usize, usize)> {
    let ds = geometry.spiral()?;
    let ball = geometry.obstacle(&ds)?;
    let x0 = geometry.start();
    let settings = geometry.run_settings();
    let nominal = simulate(&ds, &Nominal::new(&ds, ball), x0, &settings)?;
    let modulation = ModulationFilter::new(
        &ds,
        vec![ball],
        ModulationSettings::default().with_tail_effect(TABLE_TAIL_EFFECT),
    )?;
    let modulated = simulate(&ds, &modulation, x0, &settings)?;
    let mut on_h = Vec::new();
    for &safety_gain in grid.safety_gain {
        let s = Scenario {
            safety_gain,
            ..geometry
        };
        on_h.push((
            safety_gain,
            simulate(&ds, &s.cbf_on_h(&ds, ball)?, x0, &settings)?,
        ));
    }
    let (mut evaluated, mut admissible) = (0, 0);
    for &duration in grid.duration {
        let nominal = prefix(&nominal, duration, step);
        if nominal.min_safety() <= 0.0 {
            evaluated += grid.safety_gain.len() * grid.intervention_threshold.len();
            continue;
        }
        let modulated = prefix(&modulated, duration, step);
        let on_h: Vec<_> = on_h
            .iter()
            .map(|(g, t)| (*g, prefix(t, duration, step)))
            .collect();
        for &intervention_threshold in grid.intervention_threshold {
            let scenario = Scenario {
                duration,
                intervention_threshold,
                ..geometry
            };
            let metrics = scenario.metric_settings();
            let m = Metrics::of(&modulated, &nominal, &metrics);
            for (safety_gain, trace) in &on_h {
                evaluated += 1;
                let h = Metrics::of(trace, &nominal, &metrics);
                let ours = numbers(&h, &m);
                if h.min_safety <= 0.0 || m.min_safety <= 0.0 {
                    continue;
                }
                let candidate = Candidate {
                    scenario: Scenario {
                        safety_gain: *safety_gain,
                        ..scenario
                    },
                    numbers: ours,
                    distance: distance(&ours),
                };
                if engages_as_the_paper_says(trace, &modulated, intervention_threshold) {
                    keep_nearest(described, candidate.clone());
                }
                if orderings_hold(&ours) {
                    admissible += 1;
                    keep_nearest(ranked, candidate);
                }
            }
        }
    }
    Ok((evaluated, admissible))
}

impl SearchResult {
    /// The search as JSON for `results.json`: the distance, the grid, the result and the ten
    /// nearest settings.
    pub fn json(&self, grid: &SearchGrid) -> Value {
        json!({
            "distance": "sum over the eight numbers (CBF-on-h and modulation: intervention rate, total effort, peak correction, path deviation) of |ours - paper| / paper",
            "admissible": "nominal and both baselines keep min h > 0; CBF-on-h rate < modulation rate, CBF-on-h deviation > modulation deviation, CBF-on-h peak > modulation peak; the result is the nearest for which CBF-on-V intervenes exactly 0 (eta tried in grid order)",
            "modulation": format!("{TABLE_TAIL_EFFECT:?}"),
            "paper": {
                "cbf_on_h": NUMBER_NAMES.iter().zip(PAPER[0]).map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<String, Value>>(),
                "modulation": NUMBER_NAMES.iter().zip(PAPER[1]).map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<String, Value>>(),
            },
            "grid": grid.json(),
            "settings_evaluated": self.evaluated,
            "settings_admissible": self.admissible,
            "nearest_rejected_for_cbf_on_v": self.rejected_for_cbf_on_v,
            "result": self.best.json(),
            "nearest_engaging_as_described": self.described.as_ref().map(|c| {
                let mut v = c.json();
                v["orderings_hold"] = json!(orderings_hold(&c.numbers));
                v
            }),
            "nearest": self.ranked.iter().take(10).map(Candidate::json).collect::<Vec<_>>(),
        })
    }
}
