//! Training the stable Neural ODE (paper, Sec. "Neural ODE"; Manek and Kolter 2019) by velocity
//! matching on demonstrations.

use crate::error::{check_count, check_positive};
use crate::lpv::check_demonstrations;
use crate::nn::MAX_TRAINING_ITERATIONS;
use crate::nn::{export_icnn, export_mlp, icnn, init_icnn, init_mlp, mlp, project_icnn, train};
use crate::rng::SplitMix64;
use crate::tape::{Map, Tape, Var};
use crate::{Error, Trajectory};
use ds_models::neural::Activation;
use ds_models::{DynamicalSystem, StableNode, StableNodeParameters};
use nalgebra::{DMatrix, Vector2};

/// Settings of [`fit_stable_node`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct NodeSettings {
    /// Hidden units per layer of both networks (two hidden layers each): 1 to
    /// `ds_models::neural::MAX_WIDTH`.
    pub hidden: usize,
    /// alpha_L (1/s, finite, > 0): the decay rate the projection enforces.
    pub decay_rate: f64,
    /// eps of V_L = sigma_d(g - g(0)) + eps ||x~||^2 (per normalised length squared; finite,
    /// > 0).
    pub epsilon: f64,
    /// d, the width of the smoothed ReLU (finite, > 0).
    pub smoothing: f64,
    /// Full-batch Adam steps, at most [`MAX_TRAINING_ITERATIONS`](crate::MAX_TRAINING_ITERATIONS).
    pub iterations: usize,
    /// Adam's step size at the start (finite, > 0); it decays by cosine to 1% at the end.
    pub learning_rate: f64,
    /// Keep every `stride`-th sample of each demonstration (at least 1).
    pub stride: usize,
    /// Seed of the initialisation.
    pub seed: u64,
}

impl Default for NodeSettings {
    fn default() -> Self {
        Self {
            hidden: 32,
            decay_rate: 0.3,
            epsilon: 1e-2,
            smoothing: 0.1,
            iterations: 3000,
            learning_rate: 5e-3,
            stride: 10,
            seed: 7,
        }
    }
}

impl NodeSettings {
    /// These settings with [`NodeSettings::hidden`] set to `hidden`.
    pub fn with_hidden(mut self, hidden: usize) -> Self {
        self.hidden = hidden;
        self
    }
    /// These settings with [`NodeSettings::decay_rate`] set to `decay_rate`.
    pub fn with_decay_rate(mut self, decay_rate: f64) -> Self {
        self.decay_rate = decay_rate;
        self
    }
    /// These settings with [`NodeSettings::epsilon`] set to `epsilon`.
    pub fn with_epsilon(mut self, epsilon: f64) -> Self {
        self.epsilon = epsilon;
        self
    }
    /// These settings with [`NodeSettings::smoothing`] set to `smoothing`.
    pub fn with_smoothing(mut self, smoothing: f64) -> Self {
        self.smoothing = smoothing;
        self
    }
    /// These settings with [`NodeSettings::iterations`] set to `iterations`.
    pub fn with_iterations(mut self, iterations: usize) -> Self {
        self.iterations = iterations;
        self
    }
    /// These settings with [`NodeSettings::learning_rate`] set to `learning_rate`.
    pub fn with_learning_rate(mut self, learning_rate: f64) -> Self {
        self.learning_rate = learning_rate;
        self
    }
    /// These settings with [`NodeSettings::stride`] set to `stride`.
    pub fn with_stride(mut self, stride: usize) -> Self {
        self.stride = stride;
        self
    }
    /// These settings with [`NodeSettings::seed`] set to `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}

/// Progress of [`fit_stable_node`]: the step and the mean squared velocity error (normalised);
/// reported before the first step (iteration 0), every 100 steps and after the last.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeProgress {
    /// Adam steps done.
    pub iteration: usize,
    /// The loss after them.
    pub loss: f64,
}

/// A trained stable Neural ODE.
#[derive(Clone, Debug)]
pub struct NodeFit {
    /// The model, stable by construction.
    pub ds: StableNode<2>,
    /// Its weights (the JSON export).
    pub parameters: StableNodeParameters,
    /// Final loss: mean ||f~(x~) - x~_dot||^2 over the training samples (normalised units).
    pub loss: f64,
    /// Samples used.
    pub samples: usize,
}

/// The training data in the networks' frame.
pub(crate) struct NodeData {
    pub(crate) states: DMatrix<f64>,
    pub(crate) velocities: DMatrix<f64>,
    pub(crate) scale: f64,
}

/// Preprocessing: every `stride`-th sample of each demonstration without its final (zero-velocity)
/// sample, states shifted to the attractor and divided by s = the largest distance to it;
/// velocities divided by s (time is not rescaled).
pub(crate) fn prepare(
    demonstrations: &[Trajectory],
    attractor: &Vector2<f64>,
    stride: usize,
) -> Result<NodeData, Error> {
    let mut xs = Vec::new();
    let mut vs = Vec::new();
    // Every sample is checked, also those the stride skips.
    check_demonstrations(demonstrations)?;
    for (k, i) in training_samples(demonstrations, stride) {
        let d = &demonstrations[k];
        xs.push(d.positions[i] - attractor);
        vs.push(d.velocities[i]);
    }
    if xs.len() < 10 {
        return Err(Error::TooFewSamples {
            what: "the Neural ODE",
            needed: 10,
            found: xs.len(),
        });
    }
    let scale = xs.iter().map(|x| x.norm()).fold(0.0, f64::max);
    if scale <= 0.0 {
        return Err(Error::InvalidSetting {
            what: "demonstrations",
            reason: "every sample sits on the attractor",
        });
    }
    let b = xs.len();
    Ok(NodeData {
        states: DMatrix::from_fn(2, b, |r, c| xs[c][r] / scale),
        velocities: DMatrix::from_fn(2, b, |r, c| vs[c][r] / scale),
        scale,
    })
}

/// The samples the Neural ODE trains on, as (demonstration, sample index): every `stride`-th of
/// each demonstration, its last sample left out.
fn training_samples(
    demonstrations: &[Trajectory],
    stride: usize,
) -> impl Iterator<Item = (usize, usize)> + '_ {
    demonstrations.iter().enumerate().flat_map(move |(k, d)| {
        (0..d.positions.len().saturating_sub(1))
            .step_by(stride.max(1))
            .map(move |i| (k, i))
    })
}

/// The networks' parameters in one list, the nominal network's first: what Adam updates.
pub(crate) struct NodeParams {
    pub(crate) all: Vec<DMatrix<f64>>,
    /// How many of `all` belong to the nominal network.
    pub(crate) split: usize,
}

impl NodeParams {
    pub(crate) fn nominal(&self) -> &[DMatrix<f64>] {
        &self.all[..self.split]
    }

    pub(crate) fn icnn(&self) -> &[DMatrix<f64>] {
        &self.all[self.split..]
    }
}

/// The projected velocity f~ of a batch on the tape (the same arithmetic as
/// `StableNode::velocity`, batched). Returns f~ and the parameter variables (nominal, then ICNN).
pub(crate) fn velocity_on_tape(
    tape: &mut Tape,
    params: &[DMatrix<f64>],
    split: usize,
    settings: &NodeSettings,
    states: &DMatrix<f64>,
) -> (Var, Vec<Var>) {
    let vars: Vec<Var> = params.iter().map(|p| tape.leaf(p.clone())).collect();
    let (nominal, icnn_vars) = vars.split_at(split);
    let x = tape.leaf(states.clone());
    let origin = tape.leaf(DMatrix::zeros(states.nrows(), 1));
    // f^ = net(x) - net(0).
    let net = mlp(tape, nominal, Activation::Tanh, x);
    let net0 = mlp(tape, nominal, Activation::Tanh, origin);
    let net0 = tape.scale(net0, -1.0);
    let fhat = tape.add_column(net, net0);
    // V_L = sigma_d(g - g(0)) + eps |x|^2 and its gradient.
    let (g, grad_g) = icnn(tape, icnn_vars, x);
    let (g0, _) = icnn(tape, icnn_vars, origin);
    let g0 = tape.scale(g0, -1.0);
    let u = tape.add_column(g, g0);
    let sq = states.component_mul(states);
    let quad = tape.leaf(DMatrix::from_row_slice(
        1,
        states.ncols(),
        (sq.row_sum() * settings.epsilon).as_slice(),
    ));
    let relu = tape.map(u, Map::SmoothRelu(settings.smoothing));
    let v = tape.add(relu, quad);
    let slope = tape.map(u, Map::SmoothReluSlope(settings.smoothing));
    let grad = tape.mul_row(grad_g, slope);
    let lin = tape.leaf(states * (2.0 * settings.epsilon));
    let grad_v = tape.add(grad, lin);
    // f~ = f^ - grad V ReLU(grad V . f^ + alpha V) / |grad V|^2.
    let gf = tape.mul(grad_v, fhat);
    let gf = tape.sum_rows(gf);
    let av = tape.scale(v, settings.decay_rate);
    let q = tape.add(gf, av);
    let r = tape.map(q, Map::Relu);
    let gg = tape.mul(grad_v, grad_v);
    let gg = tape.sum_rows(gg);
    let gg = tape.offset(gg, 1e-300);
    let ratio = tape.div(r, gg);
    let correction = tape.mul_row(grad_v, ratio);
    let f = tape.sub(fhat, correction);
    (f, vars)
}

/// The loss mean ||f~ - x~_dot||^2 on the tape.
pub(crate) fn loss_on_tape(
    tape: &mut Tape,
    params: &[DMatrix<f64>],
    split: usize,
    settings: &NodeSettings,
    data: &NodeData,
) -> (Var, Vec<Var>) {
    let (f, vars) = velocity_on_tape(tape, params, split, settings, &data.states);
    let y = tape.leaf(data.velocities.clone());
    let e = tape.sub(f, y);
    let e2 = tape.mul(e, e);
    let s = tape.sum(e2);
    (tape.scale(s, 1.0 / data.states.ncols() as f64), vars)
}

pub(crate) fn init_params(settings: &NodeSettings) -> NodeParams {
    let mut rng = SplitMix64::new(settings.seed);
    let h = settings.hidden;
    let mut all = init_mlp(&[2, h, h, 2], &mut rng);
    let split = all.len();
    all.extend(init_icnn(2, &[h, h], &mut rng));
    NodeParams { all, split }
}

fn export(
    params: &NodeParams,
    settings: &NodeSettings,
    attractor: &Vector2<f64>,
    scale: f64,
) -> StableNodeParameters {
    StableNodeParameters {
        attractor: attractor.as_slice().to_vec(),
        scale,
        decay_rate: settings.decay_rate,
        epsilon: settings.epsilon,
        smoothing: settings.smoothing,
        nominal: export_mlp(params.nominal(), Activation::Tanh),
        lyapunov: export_icnn(params.icnn()),
    }
}

fn validate(settings: &NodeSettings) -> Result<(), Error> {
    check_count("hidden", settings.hidden, 1, ds_models::neural::MAX_WIDTH)?;
    for (what, v) in [
        ("decay_rate", settings.decay_rate),
        ("epsilon", settings.epsilon),
        ("smoothing", settings.smoothing),
        ("learning_rate", settings.learning_rate),
    ] {
        check_positive(what, v)?;
    }
    check_count(
        "iterations",
        settings.iterations,
        0,
        MAX_TRAINING_ITERATIONS,
    )?;
    check_count("stride", settings.stride, 1, usize::MAX)
}

/// Trains a stable Neural ODE converging to `attractor` on the demonstrations (velocity matching,
/// full-batch Adam with a cosine schedule, U_k >= 0 projected after every step). Deterministic
/// for a seed. `progress` is called before the first step (the initial loss), every 100 steps and
/// after the last.
pub fn fit_stable_node(
    demonstrations: &[Trajectory],
    attractor: Vector2<f64>,
    settings: &NodeSettings,
    progress: &mut dyn FnMut(NodeProgress),
) -> Result<NodeFit, Error> {
    validate(settings)?;
    if !attractor.iter().all(|a| a.is_finite()) {
        return Err(Error::NotFinite { what: "attractor" });
    }
    let data = prepare(demonstrations, &attractor, settings.stride)?;
    let mut params = init_params(settings);
    let split = params.split;
    let loss = train(
        &mut params.all,
        settings.iterations,
        settings.learning_rate,
        "Neural ODE training loss",
        |all| {
            let mut tape = Tape::new();
            let (l, vars) = loss_on_tape(&mut tape, all, split, settings, &data);
            (tape, l, vars)
        },
        |all| project_icnn(&mut all[split..]),
        &mut |iteration, loss| progress(NodeProgress { iteration, loss }),
    )?;
    let parameters = export(&params, settings, &attractor, data.scale);
    let ds = StableNode::new(parameters.clone()).map_err(Error::Uncertified)?;
    // The loss is finite in the normalised units; the velocity in state units may still
    // overflow. Checked at the samples it was trained on.
    for (demonstration, i) in training_samples(demonstrations, settings.stride) {
        let x = demonstrations[demonstration].positions[i];
        if !ds.velocity(&x).iter().all(|c| c.is_finite()) {
            return Err(Error::ModelNotFinite {
                demonstration,
                state: x.iter().copied().collect(),
                during: "a training sample",
            });
        }
    }
    Ok(NodeFit {
        ds,
        parameters,
        loss,
        samples: data.states.ncols(),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ds_models::DynamicalSystem;

    fn small_settings() -> NodeSettings {
        NodeSettings {
            hidden: 5,
            ..NodeSettings::default()
        }
    }

    fn data() -> NodeData {
        let mut rng = SplitMix64::new(3);
        let states = DMatrix::from_fn(2, 12, |_, _| 2.0 * rng.uniform() - 1.0);
        let velocities = DMatrix::from_fn(2, 12, |_, _| 2.0 * rng.uniform() - 1.0);
        NodeData {
            states,
            velocities,
            scale: 1.0,
        }
    }

    fn loss(params: &NodeParams, settings: &NodeSettings, data: &NodeData) -> f64 {
        let mut tape = Tape::new();
        let (l, _) = loss_on_tape(&mut tape, &params.all, params.split, settings, data);
        tape.value(l)[(0, 0)]
    }

    /// Every parameter gradient of the stable-NODE loss (which contains grad V_L) agrees with
    /// central finite differences.
    #[test]
    fn loss_gradients_match_finite_differences() {
        let settings = NodeSettings {
            // A slow decay keeps some samples on each side of the projection's switch.
            decay_rate: 0.5,
            ..small_settings()
        };
        let data = data();
        let mut params = init_params(&settings);
        // Push the ICNN into the quadratic and linear parts of the smoothed ReLU.
        for p in params.all[params.split..].iter_mut() {
            p.apply(|w| *w *= 3.0);
        }
        // The samples cover both branches of the projection.
        let ds = StableNode::<2>::new(export(&params, &settings, &Vector2::zeros(), 1.0)).unwrap();
        let projected = (0..data.states.ncols())
            .filter(|&c| {
                let x = Vector2::new(data.states[(0, c)], data.states[(1, c)]);
                (ds.velocity(&x) - ds.nominal_velocity(&x)).norm() > 1e-9
            })
            .count();
        assert!(
            projected > 0 && projected < data.states.ncols(),
            "{projected}"
        );
        let mut tape = Tape::new();
        let (l, vars) = loss_on_tape(&mut tape, &params.all, params.split, &settings, &data);
        let grads = tape.gradients(l);
        let mut checked = 0;
        let mut worst: f64 = 0.0;
        for (k, var) in vars.iter().enumerate() {
            let analytic = &grads[var.index()];
            for i in 0..analytic.len() {
                let h = 1e-6;
                let perturb = |params: &mut NodeParams, d: f64| params.all[k][i] += d;
                perturb(&mut params, h);
                let up = loss(&params, &settings, &data);
                perturb(&mut params, -2.0 * h);
                let down = loss(&params, &settings, &data);
                perturb(&mut params, h);
                let fd = (up - down) / (2.0 * h);
                let err = (fd - analytic[i]).abs() / (1e-6 + fd.abs().max(analytic[i].abs()));
                worst = worst.max(err);
                checked += 1;
            }
        }
        assert_eq!(checked, 120);
        assert!(worst < 1e-4, "worst relative gradient error {worst}");
    }

    /// The trainer's batched velocity equals the inference model's at every sample.
    #[test]
    fn training_forward_equals_inference() {
        let settings = small_settings();
        let data = data();
        let mut params = init_params(&settings);
        for p in params.all[params.split..].iter_mut() {
            p.apply(|w| *w *= 3.0);
        }
        let attractor = Vector2::new(0.3, -0.2);
        let scale = 2.5;
        let ds = StableNode::<2>::new(export(&params, &settings, &attractor, scale)).unwrap();
        let mut tape = Tape::new();
        let (f, _) = velocity_on_tape(
            &mut tape,
            &params.all,
            params.split,
            &settings,
            &data.states,
        );
        let f = tape.value(f);
        for c in 0..data.states.ncols() {
            let x = attractor + scale * Vector2::new(data.states[(0, c)], data.states[(1, c)]);
            let v = ds.velocity(&x) / scale;
            let err = (v - Vector2::new(f[(0, c)], f[(1, c)])).norm();
            assert!(err < 1e-12 * (1.0 + v.norm()), "sample {c}: {err}");
        }
    }
}
