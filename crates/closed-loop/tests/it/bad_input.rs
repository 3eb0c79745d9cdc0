//! Bad input to `simulate` and `simulate_sampled`: every case is refused up front with the exact
//! typed error or ends with a documented outcome, never a panic, a hang or an unbounded trace
//! (issue 11). The tables keep each case found; the property tests throw random finite, huge,
//! tiny, NaN and infinite settings and initial states at both integrators.

use closed_loop::{
    simulate, simulate_sampled, Error, Hold, RunOutcome, RunSettings, SampledSettings, Trace,
    MAX_STEPS,
};
use ds_models::{DynamicalSystem, LinearDs, SpiralDs, SpiralSettings};
use geometry::Ball;
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;
use reach_value::{ClosedFormSettings, ClosedFormValue};
use safety_qp::{
    FilterOutcome, InfeasiblePolicy, Nominal, SafetyFilter, StackedFilter, StackedSettings,
};

fn linear() -> LinearDs<2> {
    LinearDs::new(-Matrix2::identity(), Vector2::zeros()).unwrap()
}

fn far_ball() -> Ball<2> {
    Ball::new(Vector2::new(5.0, 5.0), 0.5).unwrap()
}

const X0: Vector2<f64> = Vector2::new(2.0, 0.0);

fn run_base() -> RunSettings {
    RunSettings::default()
        .with_step(0.01)
        .with_duration(10.0)
        .with_goal_tolerance(0.05)
        .with_stop_at_goal(true)
        .with_stall_speed(1e-3)
}

fn sampled_base() -> SampledSettings {
    SampledSettings::default()
        .with_plant_step(1e-3)
        .with_control_period(1e-2)
        .with_hold(Hold::Correction)
        .with_duration(2.0)
        .with_goal_tolerance(0.05)
        .with_stop_at_goal(true)
        .with_stall_speed(1e-3)
}

/// The error a run spanning `span / step` steps gets.
fn too_many(what: &'static str, span: f64, step: f64) -> Error {
    Error::TooManySteps {
        what,
        span,
        step,
        steps: (span / step).round(),
        limit: MAX_STEPS,
    }
}

fn not_finite(what: &'static str) -> Error {
    Error::NotFinite { what }
}

fn not_positive(what: &'static str, value: f64) -> Error {
    Error::NotPositive { what, value }
}

/// Which field of the nominal tick a [`Poisoned`] filter makes NaN.
#[derive(Clone, Copy, Debug)]
enum Field {
    Command,
    Nominal,
    Correction,
    Safety,
}

/// The nominal filter of `linear()` with one field NaN within `radius` of the origin.
struct Poisoned {
    field: Field,
    radius: f64,
}

impl SafetyFilter<2> for Poisoned {
    fn filter(&self, x: &Vector2<f64>) -> Result<FilterOutcome<2>, safety_qp::Error> {
        let mut o = Nominal::new(linear(), far_ball()).filter(x)?;
        if x.norm() < self.radius {
            match self.field {
                Field::Command => o.command.x = f64::NAN,
                Field::Nominal => o.nominal.x = f64::NAN,
                Field::Correction => o.correction.x = f64::NAN,
                Field::Safety => o.safety = f64::NAN,
            }
        }
        Ok(o)
    }
}

/// Passes through a constant nominal velocity with h = 1 everywhere.
struct Constant {
    velocity: Vector2<f64>,
}

impl SafetyFilter<2> for Constant {
    fn filter(&self, _: &Vector2<f64>) -> Result<FilterOutcome<2>, safety_qp::Error> {
        let mut o = Nominal::new(linear(), far_ball()).filter(&Vector2::zeros())?;
        o.command = self.velocity;
        o.nominal = self.velocity;
        o.correction = Vector2::zeros();
        o.safety = 1.0;
        Ok(o)
    }
}

/// (1e308, 0): near the largest finite speed, so that states overflow.
const FLOORING: Constant = Constant {
    velocity: Vector2::new(1e308, 0.0),
};

/// At rest.
const PARKED: Constant = Constant {
    velocity: Vector2::new(0.0, 0.0),
};

/// A finite velocity whose norm overflows.
const RUSHING: Constant = Constant {
    velocity: Vector2::new(1e200, 1e200),
};

/// Fails at every tick.
struct Failing;

impl SafetyFilter<2> for Failing {
    fn filter(&self, _: &Vector2<f64>) -> Result<FilterOutcome<2>, safety_qp::Error> {
        Err(safety_qp::Error::NoObstacle)
    }
}

/// What a case must give.
enum Expect {
    /// Refused up front with exactly this error.
    Refused(Error),
    /// Accepted; the trace satisfies the predicate (which says what it checks).
    Ends(fn(&Trace<2>) -> bool),
}

/// A run ended `NotFinite` naming `what`, keeping only finite samples before.
fn ended_not_finite(trace: &Trace<2>, what: &str) -> bool {
    matches!(trace.outcome, RunOutcome::NotFinite { what: w, .. } if w == what) && all_finite(trace)
}

fn all_finite(trace: &Trace<2>) -> bool {
    trace.samples.iter().all(|s| {
        s.time.is_finite()
            && s.safety.is_finite()
            && [s.state, s.command, s.nominal, s.correction]
                .iter()
                .all(|v| v.iter().all(|c| c.is_finite()))
    })
}

/// One row: what it is, the filter, the settings, the initial state and what it must give.
/// One row: what it is, the filter, the settings, the initial state and what it must give.
type Case<S> = (
    &'static str,
    &'static dyn SafetyFilter<2>,
    S,
    Vector2<f64>,
    Expect,
);

/// Runs every row of a table through `run` and checks its expectation; `validate` is the
/// settings' own check, which must refuse the same way (or accept where only the state is bad).
fn check_table<S: Copy>(
    cases: Vec<Case<S>>,
    run: impl Fn(&dyn SafetyFilter<2>, Vector2<f64>, &S) -> Result<Trace<2>, Error>,
    validate: impl Fn(&S) -> Result<(), Error>,
) {
    for (name, filter, settings, x0, expect) in cases {
        let got = run(filter, x0, &settings);
        match expect {
            Expect::Refused(error) => {
                assert_eq!(got.as_ref().err(), Some(&error), "{name}");
                if x0.iter().all(|c| c.is_finite()) {
                    assert_eq!(validate(&settings), Err(error), "{name}: validate");
                } else {
                    assert_eq!(validate(&settings), Ok(()), "{name}: validate");
                }
            }
            Expect::Ends(check) => {
                let trace = got.unwrap_or_else(|e| panic!("{name}: {e}"));
                assert!(
                    check(&trace),
                    "{name}: {:?}, {} samples",
                    trace.outcome,
                    trace.samples.len()
                );
            }
        }
    }
}

fn nominal() -> &'static Nominal<LinearDs<2>, Ball<2>> {
    Box::leak(Box::new(Nominal::new(linear(), far_ball())))
}

const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;

/// The cases of `simulate`, one a line so that the table reads as a table.
#[rustfmt::skip]
fn run_cases() -> Vec<Case<RunSettings>> {
    let nominal = nominal();
    let half = 0.5;
    vec![
        ("NaN step", nominal, run_base().with_step(NAN), X0, Expect::Refused(not_finite("step"))),
        ("infinite step", nominal, run_base().with_step(INF), X0, Expect::Refused(not_finite("step"))),
        ("-inf step", nominal, run_base().with_step(-INF), X0, Expect::Refused(not_finite("step"))),
        ("zero step", nominal, run_base().with_step(0.0), X0, Expect::Refused(not_positive("step", 0.0))),
        ("negative step", nominal, run_base().with_step(-0.01), X0, Expect::Refused(not_positive("step", -0.01))),
        // Used to ask for 1e301 samples (a panic on the capacity, or a hang).
        ("step 1e-300", nominal, run_base().with_step(1e-300), X0, Expect::Refused(too_many("duration", 10.0, 1e-300))),
        ("subnormal step: infinitely many steps", nominal, run_base().with_step(5e-324), X0,
            Expect::Refused(Error::TooManySteps { what: "duration", span: 10.0, step: 5e-324, steps: INF, limit: MAX_STEPS })),
        ("NaN duration", nominal, run_base().with_duration(NAN), X0, Expect::Refused(not_finite("duration"))),
        ("infinite duration", nominal, run_base().with_duration(INF), X0, Expect::Refused(not_finite("duration"))),
        ("zero duration", nominal, run_base().with_duration(0.0), X0, Expect::Refused(not_positive("duration", 0.0))),
        ("negative duration", nominal, run_base().with_duration(-1.0), X0, Expect::Refused(not_positive("duration", -1.0))),
        // Used to run (almost) forever.
        ("duration 1e300 without stop_at_goal", nominal, run_base().with_duration(1e300).with_stop_at_goal(false), X0,
            Expect::Refused(too_many("duration", 1e300, 0.01))),
        // Used to reserve 11.2 GB although the goal is reached at 3.7 s.
        ("1e5 s at 1 ms", nominal, run_base().with_duration(1e5).with_step(1e-3), X0, Expect::Refused(too_many("duration", 1e5, 1e-3))),
        // Used to panic on the capacity of the trace.
        ("1e19 steps", nominal, run_base().with_duration(1e16).with_step(1e-3), X0, Expect::Refused(too_many("duration", 1e16, 1e-3))),
        ("MAX_STEPS + 1 steps", nominal, run_base().with_duration((MAX_STEPS + 1) as f64 * half).with_step(half), X0,
            Expect::Refused(too_many("duration", (MAX_STEPS + 1) as f64 * half, half))),
        ("NaN goal tolerance", nominal, run_base().with_goal_tolerance(NAN), X0, Expect::Refused(not_finite("goal tolerance"))),
        ("infinite goal tolerance", nominal, run_base().with_goal_tolerance(INF), X0, Expect::Refused(not_finite("goal tolerance"))),
        ("zero goal tolerance", nominal, run_base().with_goal_tolerance(0.0), X0, Expect::Refused(not_positive("goal tolerance", 0.0))),
        ("negative goal tolerance", nominal, run_base().with_goal_tolerance(-1.0), X0, Expect::Refused(not_positive("goal tolerance", -1.0))),
        // Used to be accepted (and then never report a stall).
        ("NaN stall speed", nominal, run_base().with_stall_speed(NAN), X0, Expect::Refused(not_finite("stall speed"))),
        ("infinite stall speed", nominal, run_base().with_stall_speed(INF), X0, Expect::Refused(not_finite("stall speed"))),
        ("-inf stall speed", nominal, run_base().with_stall_speed(-INF), X0, Expect::Refused(not_finite("stall speed"))),
        ("negative stall speed", nominal, run_base().with_stall_speed(-1e-3), X0,
            Expect::Refused(Error::Negative { what: "stall speed", value: -1e-3 })),
        ("NaN initial state", nominal, run_base(), Vector2::new(NAN, 0.0), Expect::Refused(not_finite("initial state"))),
        ("infinite initial state", nominal, run_base(), Vector2::new(0.0, -INF), Expect::Refused(not_finite("initial state"))),
        // Accepted, with a documented end.
        ("exactly MAX_STEPS steps", &Failing, run_base().with_duration(MAX_STEPS as f64 * half).with_step(half), X0,
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::Failed { time: 0.0, .. }) && t.samples.is_empty() && t.lowest_safety.is_none())),
        // 10^6 steps allowed, 3,690 taken: the trace holds what was recorded, nothing reserved.
        ("1000 s at 1 ms stopping at the goal", nominal, run_base().with_duration(1000.0).with_step(1e-3), X0,
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::Reached { time } if (time - 40f64.ln()).abs() < 1e-3)
                && t.samples.len() == 3690 && t.samples.capacity() < 10 * t.samples.len())),
        ("zero stall speed", nominal, run_base().with_stall_speed(0.0).with_stop_at_goal(false).with_duration(1.0), X0,
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::TimedOut { distance } if (distance - 2.0 * (-1f64).exp()).abs() < 1e-9))),
        ("huge initial state 1e150", nominal, run_base(), Vector2::new(1e150, 0.0),
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::TimedOut { distance } if (distance / (1e150 * (-10f64).exp()) - 1.0).abs() < 1e-8)
                && all_finite(t))),
        ("NaN command inside a step", &Poisoned { field: Field::Command, radius: 1.0 }, run_base(), X0,
            Expect::Ends(|t| ended_not_finite(t, "command") && t.samples.iter().all(|s| s.state.norm() >= 1.0))),
        ("NaN nominal velocity at a step start", &Poisoned { field: Field::Nominal, radius: 1.0 }, run_base(), X0,
            Expect::Ends(|t| ended_not_finite(t, "nominal velocity") && t.samples.iter().all(|s| s.state.norm() >= 1.0))),
        ("NaN correction at a step start", &Poisoned { field: Field::Correction, radius: 1.0 }, run_base(), X0,
            Expect::Ends(|t| ended_not_finite(t, "correction"))),
        // A NaN h is never read as safe, nor skipped by the lowest h.
        ("NaN h inside a step", &Poisoned { field: Field::Safety, radius: 1.0 }, run_base(), X0,
            Expect::Ends(|t| ended_not_finite(t, "safety value h") && t.lowest_safety.is_some_and(|l| l.value.is_finite()))),
        ("an RK4 stage state overflows", &FLOORING, run_base().with_step(1.0), Vector2::new(1e308, 0.0),
            Expect::Ends(|t| ended_not_finite(t, "RK4 stage state") && t.samples.len() == 1)),
        ("the state overflows", &FLOORING, run_base().with_step(1.0), Vector2::new(-1.0, 0.0),
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::NotFinite { time: 0.0, what: "state" }) && t.samples.len() == 1)),
        // Finite states and commands whose norms overflow: no infinite distance or speed is reported.
        ("parked at 1e200", &PARKED, run_base().with_stop_at_goal(false), Vector2::new(1e200, 0.0),
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::NotFinite { time: 10.0, what: "distance to the attractor" }) && t.samples.len() == 1001)),
        ("commanded at 1e200 m/s", &RUSHING, run_base().with_step(1e-300).with_duration(1e-297), Vector2::new(0.5, 0.0),
            Expect::Ends(|t| ended_not_finite(t, "commanded speed") && t.samples.len() == 1001)),
    ]
}

#[test]
fn simulate_refuses_bad_settings_and_ends_documented() {
    check_table(
        run_cases(),
        |filter, x0, settings| simulate(&linear(), filter, x0, settings),
        RunSettings::validate,
    );
}

/// The cases of `simulate_sampled`, one a line.
#[rustfmt::skip]
fn sampled_cases() -> Vec<Case<SampledSettings>> {
    let nominal = nominal();
    vec![
        ("NaN plant step", nominal, sampled_base().with_plant_step(NAN), X0, Expect::Refused(not_finite("plant step"))),
        ("infinite plant step", nominal, sampled_base().with_plant_step(INF), X0, Expect::Refused(not_finite("plant step"))),
        ("zero plant step", nominal, sampled_base().with_plant_step(0.0), X0, Expect::Refused(not_positive("plant step", 0.0))),
        ("negative plant step", nominal, sampled_base().with_plant_step(-1e-3), X0, Expect::Refused(not_positive("plant step", -1e-3))),
        ("NaN control period", nominal, sampled_base().with_control_period(NAN), X0, Expect::Refused(not_finite("control period"))),
        ("infinite control period", nominal, sampled_base().with_control_period(INF), X0, Expect::Refused(not_finite("control period"))),
        ("zero control period", nominal, sampled_base().with_control_period(0.0), X0, Expect::Refused(not_positive("control period", 0.0))),
        ("negative control period", nominal, sampled_base().with_control_period(-0.01), X0,
            Expect::Refused(not_positive("control period", -0.01))),
        ("NaN duration", nominal, sampled_base().with_duration(NAN), X0, Expect::Refused(not_finite("duration"))),
        ("negative duration", nominal, sampled_base().with_duration(-2.0), X0, Expect::Refused(not_positive("duration", -2.0))),
        ("NaN goal tolerance", nominal, sampled_base().with_goal_tolerance(NAN), X0, Expect::Refused(not_finite("goal tolerance"))),
        ("zero goal tolerance", nominal, sampled_base().with_goal_tolerance(0.0), X0, Expect::Refused(not_positive("goal tolerance", 0.0))),
        ("NaN stall speed", nominal, sampled_base().with_stall_speed(NAN), X0, Expect::Refused(not_finite("stall speed"))),
        ("negative stall speed", nominal, sampled_base().with_stall_speed(-1.0), X0,
            Expect::Refused(Error::Negative { what: "stall speed", value: -1.0 })),
        // Used to grow without bound.
        ("plant step 1e-300", nominal, sampled_base().with_plant_step(1e-300).with_control_period(1e-299), X0,
            Expect::Refused(too_many("duration", 2.0, 1e-300))),
        ("duration 1e300 without stop_at_goal", nominal, sampled_base().with_duration(1e300).with_stop_at_goal(false), X0,
            Expect::Refused(too_many("duration", 1e300, 1e-3))),
        // Used to be accepted: the comparisons of the multiple check were all false on NaN.
        ("infinite period / step ratio", nominal, sampled_base().with_plant_step(1e-300).with_control_period(1e10).with_duration(1e-297), X0,
            Expect::Refused(Error::TooManySteps { what: "control period", span: 1e10, step: 1e-300, steps: INF, limit: MAX_STEPS })),
        ("a period of 2e6 plant steps", nominal, sampled_base().with_control_period(2e3), X0,
            Expect::Refused(too_many("control period", 2e3, 1e-3))),
        ("period shorter than the step", nominal, sampled_base().with_control_period(4e-4), X0,
            Expect::Refused(Error::PeriodNotMultiple { period: 4e-4, step: 1e-3 })),
        ("half a step", nominal, sampled_base().with_control_period(5e-4), X0,
            Expect::Refused(Error::PeriodNotMultiple { period: 5e-4, step: 1e-3 })),
        ("NaN initial state", nominal, sampled_base(), Vector2::new(0.0, NAN), Expect::Refused(not_finite("initial state"))),
        // Accepted, with a documented end.
        ("exactly MAX_STEPS plant steps", &Failing, sampled_base().with_plant_step(0.5).with_control_period(0.5).with_duration(MAX_STEPS as f64 * 0.5), X0,
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::Failed { time: 0.0, .. }) && t.samples.is_empty())),
        ("a period longer than the run: one tick", nominal, sampled_base().with_control_period(10.0), X0,
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::TimedOut { .. }) && t.samples.len() == 2001 && all_finite(t))),
        ("NaN command at a tick", &Poisoned { field: Field::Command, radius: 1.5 }, sampled_base(), X0,
            Expect::Ends(|t| ended_not_finite(t, "command"))),
        ("NaN correction at a tick", &Poisoned { field: Field::Correction, radius: 1.5 }, sampled_base(), X0,
            Expect::Ends(|t| ended_not_finite(t, "correction"))),
        ("the held command overflows the state", &FLOORING,
            sampled_base().with_plant_step(2.0).with_control_period(2.0).with_hold(Hold::Command).with_duration(10.0), Vector2::new(-1.0, 0.0),
            Expect::Ends(|t| matches!(t.outcome, RunOutcome::NotFinite { time: 0.0, what: "state" }) && t.samples.len() == 1)),
    ]
}

#[test]
fn simulate_sampled_refuses_bad_settings_and_ends_documented() {
    check_table(
        sampled_cases(),
        |filter, x0, settings| simulate_sampled(&linear(), filter, &far_ball(), x0, settings),
        SampledSettings::validate,
    );
}

#[test]
fn errors_name_the_numbers() {
    let e = run_base()
        .with_duration(1e5)
        .with_step(1e-3)
        .validate()
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "duration of 100000 s at a step of 0.001 s is 100000000 steps, more than the limit of 1000000"
    );
    let e = run_base().with_stall_speed(-0.5).validate().unwrap_err();
    assert_eq!(
        e.to_string(),
        "stall speed must not be negative, found -0.5"
    );
}

// ---- property tests ----

/// Values that break naive code: non-finite, signed zeros, subnormal, tiny, huge.
const SPECIAL: [f64; 13] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    -1.0,
    5e-324,
    f64::MIN_POSITIVE,
    1e-300,
    1e-9,
    1.0,
    1e300,
    f64::MAX,
];

/// A setting: a special value or an ordinary one in `ordinary`.
fn setting(ordinary: std::ops::Range<f64>) -> impl Strategy<Value = f64> {
    prop_oneof![3 => prop::sample::select(SPECIAL.to_vec()), 7 => ordinary]
}

/// A coordinate of an initial state: special or huge, or ordinary.
fn coordinate() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => prop::sample::select(vec![f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e155, f64::MAX, 1e-300, 0.0]),
        8 => -5.0..5.0,
    ]
}

fn state() -> impl Strategy<Value = Vector2<f64>> {
    (coordinate(), coordinate()).prop_map(|(a, b)| Vector2::new(a, b))
}

fn run_settings(
    step: std::ops::Range<f64>,
    duration: std::ops::Range<f64>,
) -> impl Strategy<Value = RunSettings> {
    (
        setting(step),
        setting(duration),
        setting(1e-3..1.0),
        any::<bool>(),
        setting(0.0..0.1),
    )
        .prop_map(
            |(step, duration, goal_tolerance, stop_at_goal, stall_speed)| {
                RunSettings::default()
                    .with_step(step)
                    .with_duration(duration)
                    .with_goal_tolerance(goal_tolerance)
                    .with_stop_at_goal(stop_at_goal)
                    .with_stall_speed(stall_speed)
            },
        )
}

/// The documented check of a step, period, duration or tolerance: finite and > 0.
fn positive(what: &'static str, v: f64) -> Option<Error> {
    if !v.is_finite() {
        Some(not_finite(what))
    } else if v <= 0.0 {
        Some(not_positive(what, v))
    } else {
        None
    }
}

/// The documented check of a stall speed: finite and >= 0.
fn stall(stall_speed: f64) -> Option<Error> {
    if !stall_speed.is_finite() {
        Some(not_finite("stall speed"))
    } else {
        (stall_speed < 0.0).then_some(Error::Negative {
            what: "stall speed",
            value: stall_speed,
        })
    }
}

/// At most MAX_STEPS steps of `step` in `span`.
fn span(what: &'static str, span: f64, step: f64) -> Option<Error> {
    ((span / step).round() > MAX_STEPS as f64).then(|| too_many(what, span, step))
}

fn initial(x0: &Vector2<f64>) -> Option<Error> {
    (!x0.iter().all(|c| c.is_finite())).then(|| not_finite("initial state"))
}

/// `simulate`'s documented rules, written out independently of the crate: the first error in
/// the order of the docs (step, duration, goal tolerance, stall speed, step count, initial
/// state).
fn documented_run_error(s: &RunSettings, x0: &Vector2<f64>) -> Option<Error> {
    positive("step", s.step)
        .or_else(|| positive("duration", s.duration))
        .or_else(|| positive("goal tolerance", s.goal_tolerance))
        .or_else(|| stall(s.stall_speed))
        .or_else(|| span("duration", s.duration, s.step))
        .or_else(|| initial(x0))
}

/// `simulate_sampled`'s: plant step, control period, duration, goal tolerance, stall speed,
/// step count, steps per period, whole number of steps per period, initial state.
fn documented_sampled_error(s: &SampledSettings, x0: &Vector2<f64>) -> Option<Error> {
    let ratio = s.control_period / s.plant_step;
    positive("plant step", s.plant_step)
        .or_else(|| positive("control period", s.control_period))
        .or_else(|| positive("duration", s.duration))
        .or_else(|| positive("goal tolerance", s.goal_tolerance))
        .or_else(|| stall(s.stall_speed))
        .or_else(|| span("duration", s.duration, s.plant_step))
        .or_else(|| span("control period", s.control_period, s.plant_step))
        .or_else(|| {
            ((ratio - ratio.round()).abs() > 1e-9 * ratio || ratio.round() < 1.0).then_some(
                Error::PeriodNotMultiple {
                    period: s.control_period,
                    step: s.plant_step,
                },
            )
        })
        .or_else(|| initial(x0))
}

/// What every accepted run guarantees (`steps` the run's step count at `step` s).
fn check_trace(
    trace: &Trace<2>,
    attractor: &Vector2<f64>,
    steps: usize,
    step: f64,
    goal_tolerance: f64,
    stop_at_goal: bool,
    stall_speed: f64,
) -> Result<(), TestCaseError> {
    let n = trace.samples.len();
    // Bounded memory: at most one sample per step, and no more than MAX_STEPS + 1.
    prop_assert!(
        n <= steps + 1 && steps <= MAX_STEPS,
        "{n} samples for {steps} steps"
    );
    for (k, s) in trace.samples.iter().enumerate() {
        prop_assert_eq!(s.time, k as f64 * step);
    }
    prop_assert!(all_finite(trace), "a non-finite sample");
    let min_sample = trace
        .samples
        .iter()
        .map(|s| s.safety)
        .fold(f64::INFINITY, f64::min);
    match trace.lowest_safety {
        Some(l) => prop_assert!(
            l.value.is_finite() && l.value <= min_sample,
            "{l:?} above {min_sample}"
        ),
        None => prop_assert_eq!(n, 0),
    }
    let within = |k: usize| (trace.samples[k].state - attractor).norm() <= goal_tolerance;
    let first_within = (0..n).find(|&k| within(k));
    match &trace.outcome {
        RunOutcome::Reached { time } => {
            let k = first_within
                .ok_or_else(|| TestCaseError::fail("reached without a sample within tolerance"))?;
            prop_assert_eq!(*time, trace.samples[k].time);
            if stop_at_goal {
                prop_assert_eq!(k + 1, n);
            }
        }
        RunOutcome::Stalled {
            distance,
            progress,
            commanded_speed,
        } => {
            prop_assert!(
                first_within.is_none() && n == steps + 1,
                "stalled after {n} of {steps} steps"
            );
            prop_assert_eq!(*distance, (trace.samples[n - 1].state - attractor).norm());
            prop_assert!(
                progress.is_finite() && *progress < stall_speed && commanded_speed.is_finite()
            );
        }
        RunOutcome::TimedOut { distance } => {
            prop_assert!(
                first_within.is_none() && n == steps + 1,
                "timed out after {n} of {steps} steps"
            );
            prop_assert_eq!(*distance, (trace.samples[n - 1].state - attractor).norm());
        }
        RunOutcome::Failed { time, .. } | RunOutcome::NotFinite { time, .. } => {
            // The step that starts at `time`: before its sample was recorded, or after.
            prop_assert!(
                *time == n as f64 * step || (n > 0 && *time == (n - 1) as f64 * step),
                "ended at {time} after {n} samples"
            );
            if let RunOutcome::NotFinite { what, .. } = trace.outcome {
                prop_assert!([
                    "state",
                    "RK4 stage state",
                    "command",
                    "nominal velocity",
                    "correction",
                    "safety value h",
                    "distance to the attractor",
                    "commanded speed"
                ]
                .contains(&what));
            }
        }
    }
    Ok(())
}

/// A nominal run of `ds` past a ball, checked against the documented rules.
fn nominal_run<D: DynamicalSystem<2>>(
    ds: &D,
    settings: &RunSettings,
    x0: Vector2<f64>,
) -> Result<(), TestCaseError> {
    let ball = Ball::new(Vector2::new(1.0, 1.0), 0.5).unwrap();
    let got = simulate(ds, &Nominal::new(ds, ball), x0, settings);
    let expected = documented_run_error(settings, &x0);
    prop_assert_eq!(got.as_ref().err(), expected.as_ref());
    if let Ok(trace) = got {
        let steps = (settings.duration / settings.step).round() as usize;
        check_trace(
            &trace,
            ds.attractor(),
            steps,
            settings.step,
            settings.goal_tolerance,
            settings.stop_at_goal,
            settings.stall_speed,
        )?;
    }
    Ok(())
}

fn spiral() -> SpiralDs {
    SpiralDs::new(
        SpiralSettings::default()
            .with_decay_rate(0.5)
            .with_angular_rate(2.0)
            .with_attractor(Vector2::zeros()),
    )
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// `simulate` refuses exactly the documented bad settings and states, with the documented
    /// error; what it accepts runs at most round(duration / step) <= MAX_STEPS steps and ends as
    /// documented, every recorded number finite.
    #[test]
    fn simulate_refuses_or_ends_as_documented(
        settings in run_settings(1e-3..0.5, 1e-3..10.0),
        x0 in state(),
        rotating in any::<bool>(),
    ) {
        if rotating {
            nominal_run(&spiral(), &settings, x0)?;
        } else {
            nominal_run(&linear(), &settings, x0)?;
        }
    }

    /// The same for `simulate_sampled`, with a control period that is a whole number of plant
    /// steps, or anything.
    #[test]
    fn simulate_sampled_refuses_or_ends_as_documented(
        plant_step in setting(1e-3..0.1),
        period in prop_oneof![1 => setting(1e-3..1.0).prop_map(Err), 3 => (1u32..20).prop_map(Ok)],
        command in any::<bool>(),
        duration in setting(1e-3..5.0),
        goal_tolerance in setting(1e-3..1.0),
        stop_at_goal in any::<bool>(),
        stall_speed in setting(0.0..0.1),
        x0 in state(),
    ) {
        let control_period = match period {
            Ok(n) => f64::from(n) * plant_step,
            Err(p) => p,
        };
        let settings = SampledSettings::default().with_plant_step(plant_step).with_control_period(control_period).with_hold(if command { Hold::Command } else { Hold::Correction }).with_duration(duration).with_goal_tolerance(goal_tolerance).with_stop_at_goal(stop_at_goal).with_stall_speed(stall_speed);
        let ds = spiral();
        let ball = Ball::new(Vector2::new(1.0, 1.0), 0.5).unwrap();
        let got = simulate_sampled(&ds, &Nominal::new(&ds, ball), &ball, x0, &settings);
        let expected = documented_sampled_error(&settings, &x0);
        prop_assert_eq!(got.as_ref().err(), expected.as_ref());
        if let Ok(trace) = got {
            let steps = (duration / plant_step).round() as usize;
            check_trace(&trace, ds.attractor(), steps, plant_step, goal_tolerance, stop_at_goal, stall_speed)?;
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The stacked filter with the closed-form V at random, huge and non-finite states: a typed
    /// error up front, or a run that ends as documented (a value-function error ends it
    /// `Failed`), never a panic.
    #[test]
    fn stacked_runs_refuse_or_end_as_documented(
        settings in run_settings(0.01..0.5, 1e-2..3.0),
        x0 in state(),
    ) {
        let ds = spiral();
        let ball = Ball::new(Vector2::new(1.0, 1.0), 0.5).unwrap();
        let value = ClosedFormValue::new(&ds, ball, ClosedFormSettings::default()).unwrap();
        let filter = StackedFilter::new(&ds, &value, ball, StackedSettings::default().with_value_gain(1.0).with_safety_gain(1.0).with_infeasible(InfeasiblePolicy::Priority)).unwrap();
        let got = simulate(&ds, &filter, x0, &settings);
        let expected = documented_run_error(&settings, &x0);
        prop_assert_eq!(got.as_ref().err(), expected.as_ref());
        if let Ok(trace) = got {
            let steps = (settings.duration / settings.step).round() as usize;
            check_trace(&trace, ds.attractor(), steps, settings.step, settings.goal_tolerance, settings.stop_at_goal, settings.stall_speed)?;
        }
    }
}
