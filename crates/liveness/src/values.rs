//! The value functions of a scene's DS: closed form for the analytic DS, rollout for the learned
//! ones, built on one code path by a visitor.

use crate::obstacle::Obstacle;
use crate::scene::SceneDs;
use ds_models::{DynamicalSystem, Flow};
use geometry::Union;
use nalgebra::Vector2;
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Horizon, HorizonCap, HorizonRule, MovingObstacle,
    Predictive, RolloutSettings, RolloutValue, ValueFunction, ValueInputs,
};

/// A value function of a scene: V with the DS and h it is built on, whose obstacle can be
/// replaced (a moving obstacle, quasi-static: `set_safety` re-checks Assumption 3 and the cap).
pub(crate) trait SceneValue: ValueFunction<2> + ValueInputs<2> {
    /// Replaces the obstacles (on error the old ones stay).
    fn replace(&mut self, safety: Union<Obstacle>) -> Result<(), reach_value::Error>;
    /// Sets the obstacle's predicted velocity (m/s). A static value function cannot predict
    /// motion: it accepts zero only, and refuses anything else as
    /// [`reach_value::Error::CapNeedsStaticObstacle`] (a capped value asked to move).
    fn set_velocity(&mut self, velocity: Vector2<f64>) -> Result<(), reach_value::Error> {
        if velocity == Vector2::zeros() {
            Ok(())
        } else {
            Err(reach_value::Error::CapNeedsStaticObstacle)
        }
    }
}

/// A value function that predicts its obstacle's constant-velocity motion inside the rollout
/// (the moving family: the filter's rows get dV/dt and dh/dt; docs/math.md "Moving obstacles").
impl<V: Predictive<2> + SceneValue> SceneValue for MovingObstacle<V, 2> {
    fn replace(&mut self, safety: Union<Obstacle>) -> Result<(), reach_value::Error> {
        self.value_mut().replace(safety)
    }
    fn set_velocity(&mut self, velocity: Vector2<f64>) -> Result<(), reach_value::Error> {
        MovingObstacle::set_velocity(self, velocity)
    }
}

impl<D: Flow<2>> SceneValue for ClosedFormValue<D, Union<Obstacle>> {
    fn replace(&mut self, safety: Union<Obstacle>) -> Result<(), reach_value::Error> {
        self.set_safety(safety)
    }
}

impl<D: DynamicalSystem<2>> SceneValue for RolloutValue<D, Union<Obstacle>> {
    fn replace(&mut self, safety: Union<Obstacle>) -> Result<(), reach_value::Error> {
        self.set_safety(safety)
    }
}

/// The closed-form value settings: the defaults (Lyapunov-level horizon, h_eta cap, certified
/// search) with the family's eta.
pub fn closed_form_settings(eta: f64) -> ClosedFormSettings {
    ClosedFormSettings::default().with_horizon(
        Horizon::default()
            .with_rule(HorizonRule::LyapunovLevel)
            .with_eta(eta),
    )
}

/// The rollout value settings of the learned models: those of Fig. main (b)'s exact value
/// (Dormand-Prince at rtol 1e-6, atol 1e-9 m, two dense-output samples per step) with the
/// family's eta.
pub fn rollout_settings(eta: f64) -> RolloutSettings {
    RolloutSettings::default()
        .with_horizon(
            Horizon::default()
                .with_rule(HorizonRule::LyapunovLevel)
                .with_eta(eta),
        )
        .with_relative_tolerance(1e-6)
        .with_absolute_tolerance(1e-9)
        .with_samples_per_step(2)
}

/// Work generic over the DS and its value function type.
pub(crate) trait Visit {
    /// What the work returns.
    type Output;
    /// Does the work on `ds`, whose value function for a safety function comes from `build`.
    fn visit<D, V>(
        self,
        ds: &D,
        build: &dyn Fn(Union<Obstacle>) -> Result<V, reach_value::Error>,
    ) -> Self::Output
    where
        D: DynamicalSystem<2>,
        V: SceneValue;
}

/// Runs `work` on the scene's DS with its value functions (eta = `eta`). With `predicted` (the
/// moving family) every value function predicts its obstacle's motion ([`MovingObstacle`],
/// which needs the h_eta cap off); the runner sets the velocity as the obstacle moves.
pub(crate) fn visit<W: Visit>(ds: &SceneDs<'_>, eta: f64, predicted: bool, work: W) -> W::Output {
    let uncapped = |s: ClosedFormSettings| s.with_cap(HorizonCap::Off);
    let uncapped_rollout = |s: RolloutSettings| s.with_cap(HorizonCap::Off);
    let still = Vector2::zeros();
    match (ds, predicted) {
        (SceneDs::Spiral(d), false) => {
            let s = closed_form_settings(eta);
            work.visit(d, &|o| ClosedFormValue::new(d, o, s))
        }
        (SceneDs::Spiral(d), true) => {
            let s = uncapped(closed_form_settings(eta));
            work.visit(d, &|o| {
                MovingObstacle::new(ClosedFormValue::new(d, o, s)?, still)
            })
        }
        (SceneDs::Linear(d), false) => {
            let s = closed_form_settings(eta);
            work.visit(d, &|o| ClosedFormValue::new(d, o, s))
        }
        (SceneDs::Linear(d), true) => {
            let s = uncapped(closed_form_settings(eta));
            work.visit(d, &|o| {
                MovingObstacle::new(ClosedFormValue::new(d, o, s)?, still)
            })
        }
        (SceneDs::Lpvds(d), false) => {
            let s = rollout_settings(eta);
            work.visit(*d, &|o| RolloutValue::new(*d, o, s))
        }
        (SceneDs::Lpvds(d), true) => {
            let s = uncapped_rollout(rollout_settings(eta));
            work.visit(*d, &|o| {
                MovingObstacle::new(RolloutValue::new(*d, o, s)?, still)
            })
        }
        (SceneDs::Node(d), false) => {
            let s = rollout_settings(eta);
            work.visit(*d, &|o| RolloutValue::new(*d, o, s))
        }
        (SceneDs::Node(d), true) => {
            let s = uncapped_rollout(rollout_settings(eta));
            work.visit(*d, &|o| {
                MovingObstacle::new(RolloutValue::new(*d, o, s)?, still)
            })
        }
    }
}
