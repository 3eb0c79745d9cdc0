//! The value functions of a scene's DS: closed form for the analytic DS, rollout for the learned
//! ones, built on one code path by a visitor.

use crate::obstacle::Obstacle;
use crate::scene::SceneDs;
use ds_models::{DynamicalSystem, Flow};
use geometry::Union;
use reach_value::{
    ClosedFormSettings, ClosedFormValue, Horizon, HorizonRule, RolloutSettings, RolloutValue,
    ValueFunction, ValueInputs,
};

/// A value function of a scene: V with the DS and h it is built on, whose obstacle can be
/// replaced (a moving obstacle, quasi-static: `set_safety` re-checks Assumption 3 and the cap).
pub(crate) trait SceneValue: ValueFunction<2> + ValueInputs<2> {
    /// Replaces the obstacles (on error the old ones stay).
    fn replace(&mut self, safety: Union<Obstacle>) -> Result<(), reach_value::Error>;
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
    ClosedFormSettings {
        horizon: Horizon {
            rule: HorizonRule::LyapunovLevel,
            eta,
        },
        ..ClosedFormSettings::default()
    }
}

/// The rollout value settings of the learned models: those of Fig. main (b)'s exact value
/// (Dormand-Prince at rtol 1e-6, atol 1e-9 m, two dense-output samples per step) with the
/// family's eta.
pub fn rollout_settings(eta: f64) -> RolloutSettings {
    RolloutSettings {
        horizon: Horizon {
            rule: HorizonRule::LyapunovLevel,
            eta,
        },
        relative_tolerance: 1e-6,
        absolute_tolerance: 1e-9,
        samples_per_step: 2,
        ..RolloutSettings::default()
    }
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

/// Runs `work` on the scene's DS with its value functions (eta = `eta`).
pub(crate) fn visit<W: Visit>(ds: &SceneDs<'_>, eta: f64, work: W) -> W::Output {
    match ds {
        SceneDs::Spiral(d) => {
            let s = closed_form_settings(eta);
            work.visit(d, &|o| ClosedFormValue::new(d, o, s))
        }
        SceneDs::Linear(d) => {
            let s = closed_form_settings(eta);
            work.visit(d, &|o| ClosedFormValue::new(d, o, s))
        }
        SceneDs::Lpvds(d) => {
            let s = rollout_settings(eta);
            work.visit(*d, &|o| RolloutValue::new(*d, o, s))
        }
        SceneDs::Node(d) => {
            let s = rollout_settings(eta);
            work.visit(*d, &|o| RolloutValue::new(*d, o, s))
        }
    }
}
