//! Regressing the value network V_theta on rollout targets (paper, Sec. "Neural ODE": "We learn it
//! with an MLP V_theta regressed on rollout targets {x0, min_tau h(phi_tau(x0))}").

use crate::error::{check_count, check_positive};
use crate::nn::{export_mlp, init_mlp, mlp, train};
use crate::rng::SplitMix64;
use crate::tape::{Tape, Var};
use crate::Error;
use ds_models::neural::{Activation, ValueNetwork, ValueNetworkParameters};
use nalgebra::{DMatrix, SVector};

/// Settings of [`fit_value_network`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct ValueNetSettings {
    /// Hidden units per layer (two tanh layers): 1 to `ds_models::neural::MAX_WIDTH`.
    pub hidden: usize,
    /// Full-batch Adam steps, at most [`MAX_TRAINING_ITERATIONS`](crate::MAX_TRAINING_ITERATIONS).
    pub iterations: usize,
    /// Adam's step size at the start (finite, > 0; cosine decay to 1%).
    pub learning_rate: f64,
    /// Seed of the initialisation.
    pub seed: u64,
}

impl Default for ValueNetSettings {
    fn default() -> Self {
        Self {
            hidden: 32,
            iterations: 8000,
            learning_rate: 5e-3,
            seed: 7,
        }
    }
}

impl ValueNetSettings {
    /// These settings with [`ValueNetSettings::hidden`] set to `hidden`.
    pub fn with_hidden(mut self, hidden: usize) -> Self {
        self.hidden = hidden;
        self
    }
    /// These settings with [`ValueNetSettings::iterations`] set to `iterations`.
    pub fn with_iterations(mut self, iterations: usize) -> Self {
        self.iterations = iterations;
        self
    }
    /// These settings with [`ValueNetSettings::learning_rate`] set to `learning_rate`.
    pub fn with_learning_rate(mut self, learning_rate: f64) -> Self {
        self.learning_rate = learning_rate;
        self
    }
    /// These settings with [`ValueNetSettings::seed`] set to `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}

/// A trained value network.
#[derive(Clone, Debug)]
pub struct ValueNetFit<const N: usize> {
    /// The network, ready for inference.
    pub network: ValueNetwork<N>,
    /// Final mean squared error on the (normalised) training targets.
    pub loss: f64,
}

/// Progress of [`fit_value_network`]: before the first step, every 100 steps and after the last.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueNetProgress {
    /// Adam steps done.
    pub iteration: usize,
    /// Mean squared error (normalised targets).
    pub loss: f64,
}

/// Fits V_theta to `targets` at `states` by mean squared error (inputs centred on their mean and
/// divided by their largest distance to it; targets divided by their largest magnitude).
/// Deterministic for a seed. A network whose weights allow V_theta or its gradient to overflow
/// in state units is [`Error::TrainedUnbounded`], never returned.
pub fn fit_value_network<const N: usize>(
    states: &[SVector<f64, N>],
    targets: &[f64],
    settings: &ValueNetSettings,
    progress: &mut dyn FnMut(ValueNetProgress),
) -> Result<ValueNetFit<N>, Error> {
    if states.len() != targets.len() {
        return Err(Error::SizeMismatch {
            what: "value-network targets (one per state)",
            expected: states.len(),
            found: targets.len(),
        });
    }
    if states.len() < 10 {
        return Err(Error::TooFewSamples {
            what: "the value network",
            needed: 10,
            found: states.len(),
        });
    }
    check_count("hidden", settings.hidden, 1, ds_models::neural::MAX_WIDTH)?;
    check_positive("learning_rate", settings.learning_rate)?;
    check_count(
        "iterations",
        settings.iterations,
        0,
        crate::MAX_TRAINING_ITERATIONS,
    )?;
    if let Some(index) = states.iter().position(|x| x.iter().any(|c| !c.is_finite())) {
        return Err(Error::NonFiniteData {
            what: "value-network state",
            index,
        });
    }
    if let Some(index) = targets.iter().position(|t| !t.is_finite()) {
        return Err(Error::NonFiniteData {
            what: "value-network target",
            index,
        });
    }
    let n = states.len();
    let centre = states.iter().sum::<SVector<f64, N>>() / n as f64;
    let scale = states
        .iter()
        .map(|x| (x - centre).norm())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let output_scale = targets
        .iter()
        .map(|t| t.abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let x = DMatrix::from_fn(N, n, |r, c| (states[c][r] - centre[r]) / scale);
    let y = DMatrix::from_fn(1, n, |_, c| targets[c] / output_scale);
    let mut rng = SplitMix64::new(settings.seed);
    let h = settings.hidden;
    let mut params = init_mlp(&[N, h, h, 1], &mut rng);
    let loss_of = |params: &[DMatrix<f64>]| -> (Tape, Var, Vec<Var>) {
        let mut tape = Tape::new();
        let vars: Vec<Var> = params.iter().map(|p| tape.leaf(p.clone())).collect();
        let xv = tape.leaf(x.clone());
        let out = mlp(&mut tape, &vars, Activation::Tanh, xv);
        let yv = tape.leaf(y.clone());
        let e = tape.sub(out, yv);
        let e2 = tape.mul(e, e);
        let s = tape.sum(e2);
        let l = tape.scale(s, 1.0 / n as f64);
        (tape, l, vars)
    };
    let loss = train(
        &mut params,
        settings.iterations,
        settings.learning_rate,
        "value-network training loss",
        loss_of,
        |_| {},
        &mut |iteration, loss| progress(ValueNetProgress { iteration, loss }),
    )?;
    let network = ValueNetwork::new(ValueNetworkParameters {
        centre: centre.as_slice().to_vec(),
        scale,
        output_scale,
        network: export_mlp(&params, Activation::Tanh),
    })
    .map_err(Error::Uncertified)?;
    // The loss is finite in the normalised units; V_theta = c net((x - x_c) / s) may still
    // overflow in state units. With tanh hidden layers (outputs in [-1, 1], slopes in (0, 1]),
    // |net| <= sum |w_L| + |b_L| and the backward pass's partial products stay below
    // prod max(1, ||W_l||_F), so with the scales applied (and at least 1, for the unscaled
    // intermediates) below f64::MAX / 2, V_theta and its gradient are finite wherever the first
    // layer's pre-activations are (every state short of about f64::MAX / ||W_1|| normalised
    // lengths from the data; `LearnedValue` refuses a non-finite value as an error).
    let (c, s) = (output_scale, scale);
    let last = params.len() - 2;
    let value_bound = c.max(1.0)
        * (params[last].iter().map(|w| w.abs()).sum::<f64>()
            + params[last + 1].iter().map(|b| b.abs()).sum::<f64>());
    let slope_bound = params
        .iter()
        .step_by(2)
        .fold((c / s).max(1.0), |bound, w| bound * w.norm().max(1.0));
    for (quantity, bound) in [("|V|", value_bound), ("||grad V||", slope_bound)] {
        if bound.is_nan() || bound >= 0.5 * f64::MAX {
            return Err(Error::TrainedUnbounded {
                what: "value network",
                quantity,
                bound,
            });
        }
    }
    // And at the training states themselves (implied by the bounds; checked all the same).
    for (index, x) in states.iter().enumerate() {
        let (v, g) = network.value_and_gradient(x);
        if !(v.is_finite() && g.iter().all(|c| c.is_finite())) {
            return Err(Error::TrainedNotFinite {
                what: "value network",
                index,
            });
        }
    }
    Ok(ValueNetFit { network, loss })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Vector2;

    /// The trainer's forward pass (tape, batched) equals the exported network's inference at the
    /// training states, and the exported normalisation maps the targets back.
    #[test]
    fn training_forward_equals_inference() {
        let states: Vec<Vector2<f64>> = (0..40)
            .map(|k| Vector2::new((k as f64 * 0.7).sin(), (k as f64 * 1.3).cos()) * 2.0)
            .collect();
        let targets: Vec<f64> = states.iter().map(|x| x.norm() - 1.0).collect();
        let settings = ValueNetSettings {
            hidden: 8,
            iterations: 50,
            ..ValueNetSettings::default()
        };
        let fit = fit_value_network(&states, &targets, &settings, &mut |_| {}).unwrap();
        let p = fit.network.parameters();
        let mut params = Vec::new();
        for layer in &p.network.layers {
            params.push(DMatrix::from_row_slice(
                layer.outputs,
                layer.inputs,
                &layer.weights,
            ));
            params.push(DMatrix::from_column_slice(layer.outputs, 1, &layer.bias));
        }
        let mut tape = Tape::new();
        let vars: Vec<Var> = params.iter().map(|m| tape.leaf(m.clone())).collect();
        let x = DMatrix::from_fn(2, states.len(), |r, c| {
            (states[c][r] - p.centre[r]) / p.scale
        });
        let xv = tape.leaf(x);
        let out = mlp(&mut tape, &vars, Activation::Tanh, xv);
        let mut sq = 0.0;
        for (c, s) in states.iter().enumerate() {
            let trained = tape.value(out)[(0, c)] * p.output_scale;
            let (inferred, _) = fit.network.value_and_gradient(s);
            assert!((trained - inferred).abs() <= 1e-12 * (1.0 + inferred.abs()));
            sq += ((trained - targets[c]) / p.output_scale).powi(2);
        }
        assert!((sq / states.len() as f64 - fit.loss).abs() <= 1e-12);
    }
}
