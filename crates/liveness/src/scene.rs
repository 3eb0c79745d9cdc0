//! The seeded scene generator: families, their settings, and the scenes they draw.

use crate::obstacle::{BoxObstacle, Obstacle};
use crate::rng::SplitMix64;
use crate::values::{visit, SceneValue, Visit};
use crate::Error;
use closed_loop::{Hold, RunSettings, SampledSettings};
use ds_models::{DynamicalSystem, Flow, LinearDs, LpvDs, SpiralDs, SpiralSettings, StableNode};
use geometry::{Ball, Flower, SafetyFunction, Union};
use nalgebra::{Matrix2, Vector2};
use std::f64::consts::{PI, TAU};

/// The most draws of one scene (obstacle sets, motions and starts together) before
/// [`Error::NoScene`]: with the families' settings a scene needs a few (the measured mean is
/// below 2), so the limit only stops a setting that leaves no room.
pub const MAX_REDRAWS: usize = 10_000;

/// The most runs per family a benchmark takes (the targets need 10^5).
pub const MAX_RUNS_PER_FAMILY: usize = 10_000_000;

/// A family of scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// (a) The spiral x_dot = A x, A = [[-sigma, omega], [-omega, -sigma]], sigma in [0.2, 1] 1/s,
    /// |omega| <= 3 rad/s (the measurement), closed-form value functions.
    Spiral,
    /// (b) A non-normal linear DS: A = R(theta) [[-a, b], [0, -c]] R(theta)^T with a, c in
    /// [0.3, 1.5] 1/s and a large off-diagonal |b| in [2, 6] 1/s, closed-form value functions.
    Linear,
    /// (c) The LPV-DS learned on LASA JShape (`fixtures/models/lpvds_jshape.json`), rollout value
    /// functions.
    Lpvds,
    /// (d) The stable Neural ODE learned on LASA JShape (`fixtures/models/node_jshape.json`),
    /// rollout value functions.
    Node,
    /// Spiral scenes where one obstacle moves into the nominal path mid-run, at constant velocity
    /// or by a jump ([`Motion`]); the filters see it where it is at every RK4 stage
    /// (`closed_loop::simulate_moving`).
    Moving,
    /// Spiral scenes under the sampled-data loop: the filter at 100 Hz, its command held, a 1 kHz
    /// plant (`closed_loop::simulate_sampled`).
    Sampled,
}

impl Family {
    /// Every family, in report order.
    pub const ALL: [Family; 6] = [
        Family::Spiral,
        Family::Linear,
        Family::Lpvds,
        Family::Node,
        Family::Moving,
        Family::Sampled,
    ];

    /// The family's key in reports and on the command line.
    pub fn key(&self) -> &'static str {
        match self {
            Family::Spiral => "spiral",
            Family::Linear => "linear",
            Family::Lpvds => "lpvds",
            Family::Node => "node",
            Family::Moving => "moving",
            Family::Sampled => "sampled",
        }
    }

    /// The family with key `key`.
    pub fn from_key(key: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.key() == key)
    }

    /// Whether every obstacle stays where it is.
    pub fn is_static(&self) -> bool {
        *self != Family::Moving
    }

    /// The stream of scenes: mixed into the seed so that families draw independent scenes.
    fn stream(&self) -> u64 {
        match self {
            Family::Spiral => 1,
            Family::Linear => 2,
            Family::Lpvds => 3,
            Family::Node => 4,
            Family::Moving => 5,
            Family::Sampled => 6,
        }
    }
}

impl std::fmt::Display for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.key())
    }
}

/// An axis-aligned box of the plane: where starts are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Domain {
    min: Vector2<f64>,
    max: Vector2<f64>,
}

impl Domain {
    /// The start box of the analytic families, [-3, 3]^2.
    fn analytic() -> Self {
        Self {
            min: Vector2::repeat(-3.0),
            max: Vector2::repeat(3.0),
        }
    }

    /// The box from `min` to `max` (finite, `max` above `min` in both coordinates).
    pub fn new(min: Vector2<f64>, max: Vector2<f64>) -> Result<Self, Error> {
        if !min.iter().chain(max.iter()).all(|v| v.is_finite()) {
            return Err(Error::NotFinite {
                what: "start box corner",
            });
        }
        let width = max - min;
        if !(width.x > 0.0 && width.y > 0.0 && (width.x * width.y).is_finite()) {
            return Err(Error::EmptyDomain {
                min_x: min.x,
                min_y: min.y,
                max_x: max.x,
                max_y: max.y,
            });
        }
        Ok(Self { min, max })
    }

    /// The bounding box of `points` grown by `margin` times its width and height on every side
    /// (`margin` finite, >= 0).
    pub fn around(points: &[Vector2<f64>], margin: f64) -> Result<Self, Error> {
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(Error::NotFinite {
                what: "start box margin (finite, >= 0)",
            });
        }
        let mut min = Vector2::repeat(f64::INFINITY);
        let mut max = Vector2::repeat(f64::NEG_INFINITY);
        for p in points {
            min = min.inf(p);
            max = max.sup(p);
        }
        let width = max - min;
        Domain::new(min - margin * width, max + margin * width)
    }

    /// The lower corner.
    pub fn min(&self) -> &Vector2<f64> {
        &self.min
    }

    /// The upper corner.
    pub fn max(&self) -> &Vector2<f64> {
        &self.max
    }

    /// The scene's length unit L: the longest side / 6, so that the issue's [-3, 3]^2 has L = 1 m
    /// and every length of a family scales with its box.
    pub fn length(&self) -> f64 {
        (self.max - self.min).max() / 6.0
    }

    fn sample(&self, rng: &mut SplitMix64) -> Vector2<f64> {
        Vector2::new(
            rng.range(self.min.x, self.max.x),
            rng.range(self.min.y, self.max.y),
        )
    }
}

/// Where obstacle centres are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// At a uniform angle around the attractor, the obstacle's outer circle a uniform
    /// [`FamilySettings::gap`] from it (the measurement).
    AroundAttractor,
    /// Uniformly in the start box, kept only where the obstacle's surface is at least
    /// `gap.0` from the attractor (the learned models' motion lies in that box, not around x*).
    InStartBox,
}

/// Everything a family's scenes and runs are drawn with. Lengths in the family's length unit L
/// times the numbers below (L = 1 m for the analytic families, [`Domain::length`] for the learned
/// ones), times in seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct FamilySettings {
    /// The family.
    pub family: Family,
    /// Where starts (and, with [`Placement::InStartBox`], obstacle centres) are drawn.
    pub domain: Domain,
    /// L (length unit).
    pub length: f64,
    /// Fewest and most obstacles of a scene (uniform): 1 and 5.
    pub obstacles: (u32, u32),
    /// Range of an obstacle's size, the radius of the smallest disc about its centre that holds
    /// it: 0.2 L to 0.7 L (0.2 L to 0.5 L for the moving obstacle).
    pub size: (f64, f64),
    /// Range of the gap from the attractor to an obstacle's outer circle: 0.15 L to 2.15 L.
    pub gap: (f64, f64),
    /// How obstacle centres are drawn.
    pub placement: Placement,
    /// A start is redrawn while some obstacle has h(x0) <= this: 0.02 L.
    pub start_clearance: f64,
    /// Starts per scene (the moving family: 1, each start has its own motion).
    pub starts_per_scene: usize,
    /// eta of the value functions' horizon (length unit): 0.01 m analytic, 1 mm learned.
    pub eta: f64,
    /// The RK4 runs (step, duration, goal tolerance, stall speed, stop at the goal).
    pub run: RunSettings,
    /// The sampled-data loop of [`Family::Sampled`].
    pub sampled: Option<SampledSettings>,
    /// alpha_V of the CBF on V (1/s).
    pub value_gain: f64,
    /// alpha_h of the CBF on h (1/s).
    pub safety_gain: f64,
}

impl Default for FamilySettings {
    /// The spiral family's settings ([`FamilySettings::of`] with [`Family::Spiral`]).
    fn default() -> Self {
        Self::build(Family::Spiral, &Domain::analytic())
    }
}

impl FamilySettings {
    /// These settings with [`FamilySettings::family`] set to `family`.
    pub fn with_family(mut self, family: Family) -> Self {
        self.family = family;
        self
    }
    /// These settings with [`FamilySettings::domain`] set to `domain`.
    pub fn with_domain(mut self, domain: Domain) -> Self {
        self.domain = domain;
        self
    }
    /// These settings with [`FamilySettings::length`] set to `length`.
    pub fn with_length(mut self, length: f64) -> Self {
        self.length = length;
        self
    }
    /// These settings with [`FamilySettings::obstacles`] set to `obstacles`.
    pub fn with_obstacles(mut self, obstacles: (u32, u32)) -> Self {
        self.obstacles = obstacles;
        self
    }
    /// These settings with [`FamilySettings::size`] set to `size`.
    pub fn with_size(mut self, size: (f64, f64)) -> Self {
        self.size = size;
        self
    }
    /// These settings with [`FamilySettings::gap`] set to `gap`.
    pub fn with_gap(mut self, gap: (f64, f64)) -> Self {
        self.gap = gap;
        self
    }
    /// These settings with [`FamilySettings::placement`] set to `placement`.
    pub fn with_placement(mut self, placement: Placement) -> Self {
        self.placement = placement;
        self
    }
    /// These settings with [`FamilySettings::start_clearance`] set to `start_clearance`.
    pub fn with_start_clearance(mut self, start_clearance: f64) -> Self {
        self.start_clearance = start_clearance;
        self
    }
    /// These settings with [`FamilySettings::starts_per_scene`] set to `starts_per_scene`.
    pub fn with_starts_per_scene(mut self, starts_per_scene: usize) -> Self {
        self.starts_per_scene = starts_per_scene;
        self
    }
    /// These settings with [`FamilySettings::eta`] set to `eta`.
    pub fn with_eta(mut self, eta: f64) -> Self {
        self.eta = eta;
        self
    }
    /// These settings with [`FamilySettings::run`] set to `run`.
    pub fn with_run(mut self, run: RunSettings) -> Self {
        self.run = run;
        self
    }
    /// These settings with [`FamilySettings::sampled`] set to `sampled`.
    pub fn with_sampled(mut self, sampled: Option<SampledSettings>) -> Self {
        self.sampled = sampled;
        self
    }
    /// These settings with [`FamilySettings::value_gain`] set to `value_gain`.
    pub fn with_value_gain(mut self, value_gain: f64) -> Self {
        self.value_gain = value_gain;
        self
    }
    /// These settings with [`FamilySettings::safety_gain`] set to `safety_gain`.
    pub fn with_safety_gain(mut self, safety_gain: f64) -> Self {
        self.safety_gain = safety_gain;
        self
    }
}

impl FamilySettings {
    /// The settings of `family`; `learned` is the start box of the learned families (ignored by
    /// the analytic ones, which use [-3, 3]^2).
    pub fn of(family: Family, learned: &Domain) -> Result<Self, Error> {
        Ok(Self::build(family, learned))
    }

    fn build(family: Family, learned: &Domain) -> Self {
        let analytic = Domain::analytic();
        let (domain, eta, step, duration, placement) = match family {
            Family::Lpvds => (*learned, 1e-3, 0.01, 30.0, Placement::InStartBox),
            // 20 s: each tick integrates a Neural ODE rollout (5-35 ms), and a stalled run lasts
            // the whole duration.
            Family::Node => (*learned, 1e-3, 0.02, 20.0, Placement::InStartBox),
            _ => (analytic, 0.01, 0.01, 40.0, Placement::AroundAttractor),
        };
        let length = domain.length();
        let learned_family = matches!(family, Family::Lpvds | Family::Node);
        // Goal 0.05 m on the analytic families (as the closed-loop tests), 0.1 L (about 1 mm) on
        // the learned ones, whose flow slows down near x*.
        let run = RunSettings::default()
            .with_step(step)
            .with_duration(duration)
            .with_goal_tolerance(if learned_family {
                0.1 * length
            } else {
                0.05 * length
            })
            .with_stop_at_goal(true)
            .with_stall_speed(0.01 * length);
        let sampled = (family == Family::Sampled).then_some(
            SampledSettings::default()
                .with_plant_step(0.001)
                .with_control_period(0.01)
                .with_hold(Hold::Command)
                .with_duration(run.duration)
                .with_goal_tolerance(run.goal_tolerance)
                .with_stop_at_goal(true)
                .with_stall_speed(run.stall_speed),
        );
        Self {
            family,
            domain,
            length,
            obstacles: (1, 5),
            size: (0.2 * length, 0.7 * length),
            gap: (0.15 * length, 2.15 * length),
            placement,
            start_clearance: 0.02 * length,
            starts_per_scene: match family {
                Family::Moving => 1,
                Family::Lpvds | Family::Node => 5,
                _ => 10,
            },
            eta,
            run,
            sampled,
            value_gain: 1.0,
            safety_gain: 1.0,
        }
    }

    /// The size range of the moving obstacle: 0.2 L to 0.5 L.
    pub fn moving_size(&self) -> (f64, f64) {
        (0.2 * self.length, 0.5 * self.length)
    }
}

/// The DS of a scene.
#[derive(Clone, Debug)]
pub enum SceneDs<'a> {
    /// A spiral (families spiral, moving, sampled).
    Spiral(SpiralDs),
    /// A non-normal linear DS.
    Linear(LinearDs<2>),
    /// The learned LPV-DS.
    Lpvds(&'a LpvDs<2>),
    /// The learned Neural ODE.
    Node(&'a StableNode<2>),
}

impl SceneDs<'_> {
    /// The attractor x*.
    pub fn attractor(&self) -> Vector2<f64> {
        match self {
            SceneDs::Spiral(d) => *d.attractor(),
            SceneDs::Linear(d) => *d.attractor(),
            SceneDs::Lpvds(d) => *d.attractor(),
            SceneDs::Node(d) => *d.attractor(),
        }
    }
}

/// How the moving obstacle moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotionKind {
    /// From `from` to `to` at constant velocity over [0, `arrival`], then at rest.
    ConstantVelocity,
    /// At `from` until `arrival`, at `to` from then on.
    Jump,
}

/// The motion of the moving obstacle of a [`Family::Moving`] scene: it comes to rest at `to`, a
/// point of the start's nominal path that the nominal state reaches `lead` seconds after
/// `arrival`, so the nominal run collides and a filter must go around it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// Which obstacle of the scene moves.
    pub obstacle: usize,
    /// How.
    pub kind: MotionKind,
    /// Its centre at t = 0.
    pub from: Vector2<f64>,
    /// Its centre from `arrival` on.
    pub to: Vector2<f64>,
    /// When it comes to rest (s).
    pub arrival: f64,
    /// How long after `arrival` the nominal state reaches `to` (s).
    pub lead: f64,
}

impl Motion {
    /// The velocity at time t (s): (to - from) / arrival while a constant-velocity motion is
    /// under way, zero otherwise (a jump has no velocity to predict).
    pub fn velocity_at(&self, t: f64) -> Vector2<f64> {
        match self.kind {
            MotionKind::ConstantVelocity if t < self.arrival => {
                (self.to - self.from) / self.arrival
            }
            _ => Vector2::zeros(),
        }
    }

    /// The centre at time t (s).
    pub fn centre_at(&self, t: f64) -> Vector2<f64> {
        if t >= self.arrival {
            return self.to;
        }
        match self.kind {
            MotionKind::ConstantVelocity => {
                let s = (t / self.arrival).max(0.0);
                self.from + (self.to - self.from) * s
            }
            MotionKind::Jump => self.from,
        }
    }
}

/// One scene: a DS, its obstacles, the motion of one of them (moving family) and the starts.
#[derive(Clone, Debug)]
pub struct Scene<'a> {
    /// The family.
    pub family: Family,
    /// The scene's index in its family's stream.
    pub index: usize,
    /// The DS.
    pub ds: SceneDs<'a>,
    /// The obstacles at t = 0.
    pub obstacles: Vec<Obstacle>,
    /// The moving obstacle's motion ([`Family::Moving`] only).
    pub motion: Option<Motion>,
    /// The starts, each outside every obstacle by more than the start clearance.
    pub starts: Vec<Vector2<f64>>,
    /// Obstacle sets (or motions) drawn and rejected before this one: one failed the value
    /// function's construction (Assumption 3: the eta-ball around x* must be clear), lay too
    /// close to x*, or (moving) its motion met the nominal state or came too close to x*.
    pub redraws: usize,
    /// Starts drawn within the start clearance of an obstacle and redrawn.
    pub start_redraws: usize,
}

impl Scene<'_> {
    /// The obstacles at time t (s): those of the scene with the moving one where it is at t.
    pub fn obstacles_at(&self, t: f64) -> Result<Vec<Obstacle>, Error> {
        let mut obstacles = self.obstacles.clone();
        if let Some(m) = &self.motion {
            obstacles[m.obstacle] = obstacles[m.obstacle].moved_to(m.centre_at(t))?;
        }
        Ok(obstacles)
    }

    /// Whether the obstacles' outer discs (about their centres, of radius
    /// [`Obstacle::outer_radius`]) are pairwise disjoint at t = 0 and, for a moving obstacle,
    /// where it comes to rest too, so that no two obstacles touch: the condition under which the
    /// geometric baselines' guarantees hold (CBF-on-h on the union needs a smooth h, modulation's
    /// product of Gamma weights separate obstacles), and outside which obstacles can form a
    /// concave union whose corner traps a local filter (the default filter's escape follows the
    /// boundary out of it: docs/math.md, "Escape from V < 0").
    pub fn obstacles_apart(&self) -> bool {
        let apart = |o: &[Obstacle]| {
            (0..o.len()).all(|i| {
                (0..i).all(|j| {
                    (o[i].centre() - o[j].centre()).norm()
                        > o[i].outer_radius() + o[j].outer_radius()
                })
            })
        };
        let at_rest = match &self.motion {
            Some(m) => {
                let mut o = self.obstacles.clone();
                match o[m.obstacle].moved_to(m.to) {
                    Ok(moved) => {
                        o[m.obstacle] = moved;
                        apart(&o)
                    }
                    Err(_) => false,
                }
            }
            None => true,
        };
        apart(&self.obstacles) && at_rest
    }

    /// The union of the obstacles at t = 0 (its h is the minimum of theirs).
    pub fn union(&self) -> Result<Union<Obstacle>, Error> {
        Ok(Union::new(self.obstacles.clone())?)
    }
}

/// Draws one obstacle of outer radius in `size` centred at `centre`: a ball, a box (half
/// diagonal = size, aspect angle in [pi/8, 3pi/8], any orientation) or a flower star (3 to 6
/// lobes, amplitude 10-30% of the mean radius, outer radius = size), each with probability 1/3.
fn draw_shape(
    rng: &mut SplitMix64,
    size: (f64, f64),
    centre: Vector2<f64>,
) -> Result<Obstacle, Error> {
    let kind = rng.integer(0, 2);
    let s = rng.range(size.0, size.1);
    Ok(match kind {
        0 => Obstacle::Ball(Ball::new(centre, s)?),
        1 => {
            let aspect = rng.range(PI / 8.0, 3.0 * PI / 8.0);
            let half = Vector2::new(s * aspect.cos(), s * aspect.sin());
            Obstacle::Box(BoxObstacle::new(centre, half, rng.range(0.0, PI))?)
        }
        _ => {
            let lobes = rng.integer(3, 6);
            let fraction = rng.range(0.1, 0.3);
            let mean_radius = s / (1.0 + fraction);
            Obstacle::star(
                centre,
                Flower {
                    mean_radius,
                    amplitude: fraction * mean_radius,
                    lobes,
                    orientation: rng.range(0.0, TAU),
                },
            )?
        }
    })
}

/// Draws an obstacle placed as `settings.placement` says; `None` when an in-box centre puts its
/// surface within `gap.0` of the attractor (redraw).
fn draw_obstacle(
    rng: &mut SplitMix64,
    settings: &FamilySettings,
    attractor: &Vector2<f64>,
) -> Result<Option<Obstacle>, Error> {
    match settings.placement {
        Placement::AroundAttractor => {
            // The shape's size is drawn first (inside draw_shape), so draw at the origin and move.
            let o = draw_shape(rng, settings.size, Vector2::zeros())?;
            let distance = o.outer_radius() + rng.range(settings.gap.0, settings.gap.1);
            let angle = rng.range(0.0, TAU);
            let centre = attractor + distance * Vector2::new(angle.cos(), angle.sin());
            Ok(Some(o.moved_to(centre)?))
        }
        Placement::InStartBox => {
            let centre = settings.domain.sample(rng);
            let o = draw_shape(rng, settings.size, centre)?;
            Ok((o.value(attractor) >= settings.gap.0).then_some(o))
        }
    }
}

fn draw_spiral(rng: &mut SplitMix64) -> Result<SpiralDs, Error> {
    Ok(SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(rng.range(0.2, 1.0))
            .with_angular_rate(rng.range(-3.0, 3.0))
            .with_attractor(Vector2::zeros()),
    )?)
}

fn draw_linear(rng: &mut SplitMix64) -> Result<LinearDs<2>, Error> {
    let a = rng.range(0.3, 1.5);
    let c = rng.range(0.3, 1.5);
    let b = rng.range(2.0, 6.0) * if rng.coin() { 1.0 } else { -1.0 };
    let (s, co) = rng.range(0.0, PI).sin_cos();
    let r = Matrix2::new(co, -s, s, co);
    let a = r * Matrix2::new(-a, b, 0.0, -c) * r.transpose();
    Ok(LinearDs::new(a, Vector2::zeros())?)
}

/// Whether each obstacle passes the value function's construction (Assumption 3 on the family's
/// eta): `Ok(false)` for an attractor that is not clear, other errors as they are.
struct Constructs<'o> {
    obstacles: &'o [Obstacle],
}

impl Visit for Constructs<'_> {
    type Output = Result<bool, Error>;
    fn visit<D, V>(
        self,
        _ds: &D,
        build: &dyn Fn(Union<Obstacle>) -> Result<V, reach_value::Error>,
    ) -> Self::Output
    where
        D: DynamicalSystem<2>,
        V: SceneValue,
    {
        for o in self.obstacles {
            match build(Union::new(vec![*o])?) {
                Ok(_) => {}
                Err(reach_value::Error::AttractorNotClear { .. }) => return Ok(false),
                Err(e) => return Err(e.into()),
            }
        }
        Ok(true)
    }
}

/// The distance from `p` to the segment from `a` to `b`.
fn distance_to_segment(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let ab = b - a;
    let length_squared = ab.norm_squared();
    let s = if length_squared > 0.0 {
        ((p - a).dot(&ab) / length_squared).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + s * ab)).norm()
}

/// The models and start box the learned families need (the caller loads the fixtures).
#[derive(Clone, Copy, Debug)]
pub struct Models<'a> {
    /// The LPV-DS of [`Family::Lpvds`].
    pub lpvds: Option<&'a LpvDs<2>>,
    /// The Neural ODE of [`Family::Node`].
    pub node: Option<&'a StableNode<2>>,
    /// The start box of both learned families.
    pub learned_domain: Domain,
}

/// Draws scene `index` of a family: a pure function of (seed, family, index).
pub(crate) fn draw_scene<'a>(
    settings: &FamilySettings,
    models: &Models<'a>,
    seed: u64,
    index: usize,
) -> Result<Scene<'a>, Error> {
    let family = settings.family;
    let mut rng = SplitMix64::for_item(seed, &[family.stream(), index as u64]);
    let mut redraws = 0;
    let mut start_redraws = 0;
    let no_scene = |draws: usize| Error::NoScene {
        family,
        index,
        redraws: draws,
        limit: MAX_REDRAWS,
    };
    loop {
        if redraws + start_redraws >= MAX_REDRAWS {
            return Err(no_scene(redraws + start_redraws));
        }
        let ds = match family {
            Family::Spiral | Family::Moving | Family::Sampled => {
                SceneDs::Spiral(draw_spiral(&mut rng)?)
            }
            Family::Linear => SceneDs::Linear(draw_linear(&mut rng)?),
            Family::Lpvds => SceneDs::Lpvds(models.lpvds.ok_or(Error::MissingModel { family })?),
            Family::Node => SceneDs::Node(models.node.ok_or(Error::MissingModel { family })?),
        };
        let attractor = ds.attractor();
        let (low, high) = settings.obstacles;
        let count = rng.integer(low, high) - u32::from(family == Family::Moving);
        let mut obstacles = Vec::new();
        for _ in 0..count {
            if let Some(o) = draw_obstacle(&mut rng, settings, &attractor)? {
                obstacles.push(o);
            }
        }
        if obstacles.len() != count as usize
            || !visit(
                &ds,
                settings.eta,
                false,
                Constructs {
                    obstacles: &obstacles,
                },
            )?
        {
            redraws += 1;
            continue;
        }
        let clear = |x: &Vector2<f64>, obstacles: &[Obstacle]| {
            obstacles
                .iter()
                .all(|o| o.value(x) > settings.start_clearance)
        };
        let mut starts = Vec::new();
        while starts.len() < settings.starts_per_scene {
            if redraws + start_redraws >= MAX_REDRAWS {
                return Err(no_scene(redraws + start_redraws));
            }
            let x0 = settings.domain.sample(&mut rng);
            if clear(&x0, &obstacles) {
                starts.push(x0);
            } else {
                start_redraws += 1;
            }
        }
        let mut motion = None;
        if let (Family::Moving, SceneDs::Spiral(spiral)) = (family, &ds) {
            match draw_motion(&mut rng, settings, spiral, &starts[0], obstacles.len())? {
                Some((o, m))
                    if visit(
                        &ds,
                        settings.eta,
                        false,
                        Constructs {
                            obstacles: &[o, o.moved_to(m.to)?],
                        },
                    )? =>
                {
                    obstacles.push(o);
                    motion = Some(m);
                }
                _ => {
                    redraws += 1;
                    continue;
                }
            }
        }
        return Ok(Scene {
            family,
            index,
            ds,
            obstacles,
            motion,
            starts,
            redraws,
            start_redraws,
        });
    }
}

/// Draws the moving obstacle of a moving scene (at its t = 0 position) and its motion for the
/// start `x0`: size in [`FamilySettings::moving_size`], arrival in [0.5, 2.5] s, lead in
/// [0.5, 1.5] s, rest point `to` = the nominal state at arrival + lead; constant velocity (speed
/// 0.2 L/s to 1 L/s, any direction) or a jump (from 1 L to 2.5 L away, any direction), each with
/// probability 1/2. `None` (redraw) when the obstacle's outer circle would come within `gap.0`
/// of the attractor on its way, or within 0.1 L of the nominal state before it comes to rest.
fn draw_motion(
    rng: &mut SplitMix64,
    settings: &FamilySettings,
    ds: &SpiralDs,
    x0: &Vector2<f64>,
    index: usize,
) -> Result<Option<(Obstacle, Motion)>, Error> {
    let length = settings.length;
    let arrival = rng.range(0.5, 2.5);
    let lead = rng.range(0.5, 1.5);
    let to = ds.flow(x0, arrival + lead);
    let shape = draw_shape(rng, settings.moving_size(), to)?;
    let angle = rng.range(0.0, TAU);
    let direction = Vector2::new(angle.cos(), angle.sin());
    let (kind, from) = if rng.coin() {
        let speed = rng.range(0.2, 1.0) * length;
        (
            MotionKind::ConstantVelocity,
            to - direction * speed * arrival,
        )
    } else {
        let distance = rng.range(1.0, 2.5) * length;
        (MotionKind::Jump, to + direction * distance)
    };
    let motion = Motion {
        obstacle: index,
        kind,
        from,
        to,
        arrival,
        lead,
    };
    let outer = shape.outer_radius();
    let attractor = ds.attractor();
    let swept = match kind {
        MotionKind::ConstantVelocity => distance_to_segment(attractor, &from, &to),
        MotionKind::Jump => (attractor - from).norm().min((attractor - to).norm()),
    };
    if swept < outer + settings.gap.0 {
        return Ok(None);
    }
    // The nominal state and the obstacle's outer circle stay 0.1 L apart until it is at rest.
    let checks = (arrival / 0.01).ceil() as usize;
    for k in 0..=checks {
        let t = arrival * k as f64 / checks as f64;
        let x = ds.flow(x0, t);
        if (x - motion.centre_at(t)).norm() < outer + 0.1 * length {
            return Ok(None);
        }
    }
    Ok(Some((shape.moved_to(from)?, motion)))
}
