//! The SE(3) skills on the simulated FR3 (paper, Sec. "SE(3) LieFlow on the Franka Arm"), shared
//! by Table II and Fig. "reactive": the committed LieFlow weights, the demonstration start, the
//! arm at that start, the obstacle on the nominal path, and the two filters.

use super::Produced;
use anyhow::{anyhow, bail, Context as _, Result};
use arm::{fr3, solve_pose, JointLimits, JointVector, PoseSolveSettings, SerialChain};
use closed_loop::{
    simulate_arm, ArmRunError, ArmRunSettings, ArmScene, ArmSetup, ArmTrace, StaticObstacle,
};
use ds_models::lieflow::LieFlowParameters;
use ds_models::LieFlowDs;
use geometry::Ball;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use reach_value::{ChartSafety, ClosedFormSettings, ClosedFormValue};
use safety_qp::{BarrierFilter, BarrierSettings, CbfOnH, CbfOnHSettings, Nominal, SafetyFilter};
use se3::GoalChart;
use serde_json::json;

/// The obstacle's physical radius, m (the paper's 5 cm sphere).
pub const OBSTACLE_RADIUS: f64 = 0.05;
/// The safety buffer added to it, m: the filters keep the TCP outside r_buf = 8 cm.
pub const SAFETY_BUFFER: f64 = 0.03;
/// r_buf, m.
pub const BUFFERED_RADIUS: f64 = OBSTACLE_RADIUS + SAFETY_BUFFER;

/// The committed weights file of a skill.
#[derive(serde::Deserialize)]
struct SkillFile {
    skill: String,
    goal_translation: [f64; 3],
    goal_quaternion_wxyz: [f64; 4],
    lieflow: LieFlowParameters,
}

/// A learned skill: its goal pose H_o, its LieFlow DS on the goal chart, and the demonstration
/// start it runs from.
pub struct Skill {
    pub id: &'static str,
    pub goal: Isometry3<f64>,
    pub ds: LieFlowDs,
    pub start: Isometry3<f64>,
}

impl Skill {
    pub fn chart(&self) -> Result<GoalChart> {
        Ok(GoalChart::new(self.goal)?)
    }
}

/// `fixtures/models/lieflow_<id>.json` (made by `cargo xtask train-lieflow`).
pub fn load_weights(id: &str) -> Result<(Isometry3<f64>, LieFlowDs)> {
    let path = crate::workspace_root().join(format!("fixtures/models/lieflow_{id}.json"));
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let file: SkillFile =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if file.skill != id {
        bail!(
            "{} holds skill `{}`, not `{id}`",
            path.display(),
            file.skill
        );
    }
    let [w, i, j, k] = file.goal_quaternion_wxyz;
    let norm = (w * w + i * i + j * j + k * k).sqrt();
    if !norm.is_finite() || (norm - 1.0).abs() > 1e-6 {
        bail!(
            "{}: the goal quaternion is not a unit quaternion (norm {norm})",
            path.display()
        );
    }
    let goal = Isometry3::from_parts(
        Translation3::from(Vector3::from(file.goal_translation)),
        UnitQuaternion::from_quaternion(Quaternion::new(w, i, j, k)),
    );
    let ds = LieFlowDs::new(file.lieflow)
        .with_context(|| format!("the LieFlow weights of {}", path.display()))?;
    Ok((goal, ds))
}

/// The skill with the first pose of its first CLFD demonstration as the start, or the `Produced`
/// of a skipped output when CLFD is not available.
pub fn skill_or_skip(
    id: &'static str,
    source: &datasets::Source,
    output: &str,
) -> Result<std::result::Result<Skill, Produced>> {
    let (goal, ds) = load_weights(id)?;
    let demos = match datasets::load_clfd(id, source) {
        Ok((demos, _)) => demos,
        Err(e @ datasets::Error::Unavailable { .. }) => {
            return Ok(Err(Produced {
                results: json!({}),
                skipped: Some(format!(
                    "CLFD {id} is not available, {output} not regenerated: {e}"
                )),
            }))
        }
        Err(e) => return Err(anyhow!(e).context(format!("CLFD {id} for {output}"))),
    };
    let start = demos
        .first()
        .and_then(|d| d.poses().first().copied())
        .ok_or_else(|| anyhow!("CLFD {id} has no demonstration"))?;
    Ok(Ok(Skill {
        id,
        goal,
        ds,
        start,
    }))
}

/// The FR3 (built-in kinematics and limits, the Franka Hand's TCP) at the skill's start: the
/// demonstrated poses are read as TCP poses in the FR3's base frame (the CLFD demonstrations were
/// recorded on a Panda, whose kinematics the FR3 shares), and the start configuration is
/// `arm::solve_pose` from the home posture.
pub fn arm_at_start(skill: &Skill) -> Result<ArmSetup> {
    let chain = SerialChain::fr3();
    let limits = JointLimits::fr3();
    let start = solve_pose(
        &chain,
        &limits,
        &JointVector::from(fr3::HOME),
        &skill.start,
        &PoseSolveSettings::default(),
    )
    .with_context(|| format!("the FR3 configuration of the {} start", skill.id))?;
    Ok(ArmSetup {
        chain,
        limits,
        start,
    })
}

/// The run settings of both outputs: filter at 100 Hz, shaper and plant at 1 kHz, 40 s, stop
/// within 1 cm and 0.05 rad of the goal.
pub fn run_settings() -> ArmRunSettings {
    ArmRunSettings::default()
}

/// The chart safety function of a ball of radius r_buf at `centre`.
pub fn chart_ball(skill: &Skill, centre: Vector3<f64>) -> Result<ChartSafety<Ball<3>>> {
    Ok(ChartSafety::new(
        skill.goal,
        Ball::new(centre, BUFFERED_RADIUS)?,
    )?)
}

/// The unfiltered skill on the arm, h measured against `ball` (r_buf) at `centre`.
pub fn nominal_run(skill: &Skill, setup: &ArmSetup, centre: Vector3<f64>) -> Result<ArmTrace> {
    let safety = chart_ball(skill, centre)?;
    let mut filter = Nominal::new(&skill.ds, safety);
    let mut scene = StaticObstacle(Ball::new(centre, BUFFERED_RADIUS)?);
    run(skill, &mut filter, &mut scene, setup)
}

/// One run of `filter` in `scene`.
pub fn run<F: SafetyFilter<6>, S: ArmScene<F>>(
    skill: &Skill,
    filter: &mut F,
    scene: &mut S,
    setup: &ArmSetup,
) -> Result<ArmTrace> {
    simulate_arm(&skill.chart()?, filter, scene, setup, &run_settings())
        .with_context(|| format!("running {} on the simulated arm", skill.id))
}

/// The reachability filter ("ours"): the project's default `BarrierFilter` on the exact
/// closed-form V of the LieFlow DS (`ClosedFormValue` with `ChartSafety`).
pub type ReachFilter<'a> =
    BarrierFilter<Vec<ClosedFormValue<&'a LieFlowDs, ChartSafety<Ball<3>>>>, 6>;

/// [`ReachFilter`] for the ball of radius r_buf at `centre`.
pub fn reach_filter(skill: &Skill, centre: Vector3<f64>) -> Result<ReachFilter<'_>> {
    let value = ClosedFormValue::new(
        &skill.ds,
        chart_ball(skill, centre)?,
        ClosedFormSettings::default(),
    )
    .with_context(|| format!("the value function of {}", skill.id))?;
    Ok(BarrierFilter::new(vec![value], BarrierSettings::default())?)
}

/// alpha_h of the distance CBF, 1/s. The paper gives no gain for its baseline but says it "stays
/// dormant until the buffer is reached and engages only ~0.1 s ahead"; the row
/// grad h . (f + u) + alpha_h h >= 0 first binds where the approach speed -dh/dt exceeds alpha_h h,
/// i.e. about 1 / alpha_h seconds before the buffer at a steady approach, so 10 1/s is the
/// baseline the paper describes (with the figures' 1 1/s it engages seconds ahead at these
/// speeds, a smoother but more anticipatory barrier).
pub const DISTANCE_GAIN: f64 = 10.0;

/// The distance CBF baseline h = ||p_ee - c|| - r_buf on the same policy (alpha_h =
/// [`DISTANCE_GAIN`]), on the chart: grad h . (f + u) + alpha_h h >= 0 with h read through
/// `ChartSafety`.
pub fn distance_filter(skill: &Skill, centre: Vector3<f64>) -> Result<DistanceFilter<'_>> {
    Ok(CbfOnH::new(
        &skill.ds,
        chart_ball(skill, centre)?,
        CbfOnHSettings::default().with_safety_gain(DISTANCE_GAIN),
    )?)
}

/// The TCP path's arc length up to each sample, m.
pub fn arc_lengths(trace: &ArmTrace) -> Vec<f64> {
    let mut s = 0.0;
    let mut out = Vec::with_capacity(trace.samples.len());
    let mut last = None::<Vector3<f64>>;
    for sample in &trace.samples {
        if let Some(p) = last {
            s += (sample.position - p).norm();
        }
        out.push(s);
        last = Some(sample.position);
    }
    out
}

/// The point of the nominal TCP path at `fraction` of its arc length, and the path's unit
/// tangent there.
pub fn point_along(trace: &ArmTrace, fraction: f64) -> Result<(Vector3<f64>, Vector3<f64>)> {
    let arcs = arc_lengths(trace);
    let total = *arcs.last().ok_or_else(|| anyhow!("empty nominal run"))?;
    if total <= 0.0 {
        bail!("the nominal TCP path does not move");
    }
    let k = arcs
        .iter()
        .position(|&s| s >= fraction * total)
        .unwrap_or(arcs.len() - 1)
        .clamp(1, arcs.len() - 1);
    let s = &trace.samples;
    let tangent = (s[(k + 1).min(s.len() - 1)].position - s[k - 1].position)
        .try_normalize(1e-12)
        .ok_or_else(|| anyhow!("the nominal TCP path stops at {fraction} of its length"))?;
    Ok((s[k].position, tangent))
}

/// A unit vector normal to `tangent`, horizontal where the tangent is not vertical.
pub fn side_normal(tangent: &Vector3<f64>) -> Vector3<f64> {
    tangent
        .cross(&Vector3::z())
        .try_normalize(1e-6)
        .unwrap_or_else(|| tangent.cross(&Vector3::x()).normalize())
}

/// [`distance_filter`]'s type.
pub type DistanceFilter<'a> = CbfOnH<&'a LieFlowDs, ChartSafety<Ball<3>>>;

/// A filter on `skill` whose sphere can be moved between ticks.
pub trait MovableSphere<'a> {
    /// Moves the sphere (radius r_buf) to `centre`.
    fn move_sphere(&mut self, skill: &'a Skill, centre: Vector3<f64>) -> Result<()>;
}

impl<'a> MovableSphere<'a> for ReachFilter<'a> {
    /// `ClosedFormValue::set_safety` (Assumption 3 re-checked, nothing rebuilt).
    fn move_sphere(&mut self, skill: &'a Skill, centre: Vector3<f64>) -> Result<()> {
        for value in self.values_mut().iter_mut() {
            value.set_safety(chart_ball(skill, centre)?)?;
        }
        Ok(())
    }
}

impl<'a> MovableSphere<'a> for DistanceFilter<'a> {
    /// The CBF on the moved sphere (it holds only the DS reference and the sphere).
    fn move_sphere(&mut self, skill: &'a Skill, centre: Vector3<f64>) -> Result<()> {
        *self = distance_filter(skill, centre)?;
        Ok(())
    }
}

/// The unfiltered skill, as a filter.
pub type NominalFilter<'a> = Nominal<&'a LieFlowDs, ChartSafety<Ball<3>>>;

impl<'a> MovableSphere<'a> for NominalFilter<'a> {
    /// Nothing to filter: only the reported h changes.
    fn move_sphere(&mut self, skill: &'a Skill, centre: Vector3<f64>) -> Result<()> {
        *self = Nominal::new(&skill.ds, chart_ball(skill, centre)?);
        Ok(())
    }
}

/// Where a sphere is at time t: far out of the scene ([`HIDDEN_HEIGHT`] above the goal) before
/// `appear`, then on the straight line from `from` to `to` at constant speed over [t0, t1]
/// (t1 <= t0: a jump at t0), at `to` afterwards.
#[derive(Clone, Copy, Debug)]
pub struct Script {
    pub appear: f64,
    pub from: Vector3<f64>,
    pub to: Vector3<f64>,
    pub t0: f64,
    pub t1: f64,
}

/// Before it appears, a scripted sphere sits this far above the goal, m (out of every path).
pub const HIDDEN_HEIGHT: f64 = 10.0;

impl Script {
    /// The centre at `time` (s), given the goal position.
    pub fn centre(&self, time: f64, goal: &Vector3<f64>) -> Vector3<f64> {
        if time < self.appear {
            return goal + Vector3::new(0.0, 0.0, HIDDEN_HEIGHT);
        }
        if self.t1 <= self.t0 {
            return if time < self.t0 { self.from } else { self.to };
        }
        let s = ((time - self.t0) / (self.t1 - self.t0)).clamp(0.0, 1.0);
        self.from + (self.to - self.from) * s
    }
}

/// The scene of a scripted sphere (radius r_buf): its truth at every plant step, and the filter
/// told of it before every tick at which it has moved.
pub struct ScriptedSphere<'a> {
    pub skill: &'a Skill,
    pub script: Script,
    told: Option<Vector3<f64>>,
}

impl<'a> ScriptedSphere<'a> {
    pub fn new(skill: &'a Skill, script: Script) -> Self {
        Self {
            skill,
            script,
            told: None,
        }
    }

    pub fn centre(&self, time: f64) -> Vector3<f64> {
        self.script
            .centre(time, &self.skill.goal.translation.vector)
    }
}

impl<'a, F: MovableSphere<'a>> ArmScene<F> for ScriptedSphere<'a> {
    type Obstacle = Ball<3>;

    fn obstacle(&self, time: f64) -> Result<Ball<3>, ArmRunError> {
        Ball::new(self.centre(time), BUFFERED_RADIUS).map_err(|e| ArmRunError::Scene(e.to_string()))
    }

    fn update(&mut self, time: f64, filter: &mut F) -> Result<(), ArmRunError> {
        let centre = self.centre(time);
        if self.told != Some(centre) {
            filter
                .move_sphere(self.skill, centre)
                .map_err(|e| ArmRunError::Scene(format!("{e:#}")))?;
            self.told = Some(centre);
        }
        Ok(())
    }
}
