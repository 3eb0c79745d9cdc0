//! A value function regressed by a network (paper, Sec. "Neural ODE": V_theta).

use crate::{check_state, Error, Minimiser, MinimiserKind, ValueFunction, ValueSample};
use ds_models::neural::ValueNetwork;
use nalgebra::SVector;

/// V_theta: an MLP regressed on exact rollout targets min_tau h(phi_tau(x0)) (paper, Sec.
/// "Neural ODE"), with its gradient from one reverse pass of the network. It is an
/// approximation: unlike [`crate::RolloutValue`] it carries no guarantee that {V_theta >= 0} is
/// forward invariant, and where V_theta >= 0 but the exact V < 0 (a false-safe state) the filter
/// does not correct a DS that will collide. Report its false-safe rate (as `cargo xtask
/// reproduce-paper` does) before relying on it; the exact rollout V through the same DS is the
/// alternative. Does not allocate.
///
/// # Examples
/// ```
/// use ds_models::neural::{Activation, Dense, MlpParameters, ValueNetwork, ValueNetworkParameters};
/// use reach_value::{LearnedValue, ValueFunction};
/// use nalgebra::Vector2;
///
/// // V_theta(x) = 2 * (x0 - 1): a one-layer "network".
/// let network = ValueNetwork::<2>::new(ValueNetworkParameters {
///     centre: vec![1.0, 0.0],
///     scale: 1.0,
///     output_scale: 2.0,
///     network: MlpParameters {
///         activation: Activation::Tanh,
///         layers: vec![Dense { inputs: 2, outputs: 1, weights: vec![1.0, 0.0], bias: vec![0.0] }],
///     },
/// })?;
/// let v = LearnedValue::new(network).evaluate(&Vector2::new(3.0, 5.0)).unwrap();
/// assert_eq!((v.value, v.gradient), (4.0, Vector2::new(2.0, 0.0)));
/// # Ok::<(), ds_models::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct LearnedValue<const N: usize> {
    network: ValueNetwork<N>,
}

impl<const N: usize> LearnedValue<N> {
    /// The value function of a trained network.
    pub fn new(network: ValueNetwork<N>) -> Self {
        Self { network }
    }

    /// The network.
    pub fn network(&self) -> &ValueNetwork<N> {
        &self.network
    }
}

impl<const N: usize> ValueFunction<N> for LearnedValue<N> {
    fn evaluate(&self, x: &SVector<f64, N>) -> Result<ValueSample<N>, Error> {
        check_state(x)?;
        let (value, gradient) = self.network.value_and_gradient(x);
        if !(value.is_finite() && ds_models::all_finite(&gradient)) {
            return Err(Error::NotFinite {
                what: "learned value V_theta(x) or its gradient",
            });
        }
        Ok(ValueSample {
            value,
            gradient,
            minimiser: Minimiser {
                time: f64::NAN,
                kind: MinimiserKind::Learned,
                tie: false,
                head_on: false,
            },
            horizon: f64::NAN,
        })
    }
}
