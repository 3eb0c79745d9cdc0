//! Training the diffeomorphic latent-space DS (paper, Sec. "Latent-Space DS"; Rana et al.,
//! "Euclideanizing flows") by velocity matching: the bijection psi of `ds_models::latent` is fitted
//! so that x_dot = J_psi(x)^-1 y_dot(psi(x)) matches the demonstrated velocities (docs/math.md,
//! "Latent-space DS").

use crate::error::{check_count, check_positive};
use crate::nn::{train, MAX_TRAINING_ITERATIONS};
use crate::node::{prepare, NodeData};
use crate::rng::SplitMix64;
use crate::tape::{Map, Tape, Var};
use crate::{Error, Trajectory};
use ds_models::latent::{
    BijectionParameters, CouplingParameters, LatentDynamics, MAX_COUPLING_LAYERS, MAX_FEATURES,
};
use ds_models::{LatentDs, LatentDsParameters};
use nalgebra::{DMatrix, Vector2};

/// Settings of [`fit_latent_ds`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LatentSettings {
    /// Coupling layers, 1 to `ds_models::latent::MAX_COUPLING_LAYERS`.
    pub layers: usize,
    /// Random-Fourier features per layer, 1 to `ds_models::latent::MAX_FEATURES`.
    pub features: usize,
    /// Standard deviation of the random frequencies omega_j (1 / normalised length; the states
    /// are divided by their largest distance to x*), finite and > 0.
    pub frequency_scale: f64,
    /// The latent flow the model is trained with and keeps; the unit-speed decay's core radius
    /// (latent seconds) bounds the decay rate near x*, so fixed-step integration does not chatter.
    pub dynamics: LatentDynamics,
    /// Full-batch Adam steps, at most [`MAX_TRAINING_ITERATIONS`].
    pub iterations: usize,
    /// Adam's step size at the start (finite, > 0); it decays by cosine to 1% at the end.
    pub learning_rate: f64,
    /// Keep every `stride`-th sample of each demonstration (at least 1).
    pub stride: usize,
    /// Seed of the random features and rotations.
    pub seed: u64,
}

impl Default for LatentSettings {
    /// The setting of the committed `fixtures/models/latent_jshape.json` (Fig. "main" (d)-(e)):
    /// 10 layers of 16 features, frequency scale 2, unit-speed decay with core radius 0.02,
    /// 1000 Adam steps from 1e-2, stride 10, seed 7.
    fn default() -> Self {
        Self {
            layers: 10,
            features: 16,
            frequency_scale: 2.0,
            dynamics: LatentDynamics::UnitSpeed { core_radius: 0.02 },
            iterations: 1000,
            learning_rate: 1e-2,
            stride: 10,
            seed: 7,
        }
    }
}

impl LatentSettings {
    /// These settings with [`LatentSettings::layers`] set to `layers`.
    pub fn with_layers(mut self, layers: usize) -> Self {
        self.layers = layers;
        self
    }
    /// These settings with [`LatentSettings::features`] set to `features`.
    pub fn with_features(mut self, features: usize) -> Self {
        self.features = features;
        self
    }
    /// These settings with [`LatentSettings::frequency_scale`] set to `frequency_scale`.
    pub fn with_frequency_scale(mut self, frequency_scale: f64) -> Self {
        self.frequency_scale = frequency_scale;
        self
    }
    /// These settings with [`LatentSettings::dynamics`] set to `dynamics`.
    pub fn with_dynamics(mut self, dynamics: LatentDynamics) -> Self {
        self.dynamics = dynamics;
        self
    }
    /// These settings with [`LatentSettings::iterations`] set to `iterations`.
    pub fn with_iterations(mut self, iterations: usize) -> Self {
        self.iterations = iterations;
        self
    }
    /// These settings with [`LatentSettings::learning_rate`] set to `learning_rate`.
    pub fn with_learning_rate(mut self, learning_rate: f64) -> Self {
        self.learning_rate = learning_rate;
        self
    }
    /// These settings with [`LatentSettings::stride`] set to `stride`.
    pub fn with_stride(mut self, stride: usize) -> Self {
        self.stride = stride;
        self
    }
    /// These settings with [`LatentSettings::seed`] set to `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}

/// Progress of [`fit_latent_ds`]: Adam steps done and the loss after them (mean squared velocity
/// error over the mean squared demonstrated speed); reported before the first step, every 100
/// steps and after the last.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatentProgress {
    /// Adam steps done.
    pub iteration: usize,
    /// The loss after them.
    pub loss: f64,
}

/// A trained latent-space DS.
#[derive(Clone, Debug)]
pub struct LatentFit {
    /// The model.
    pub ds: LatentDs,
    /// Its weights (the JSON export).
    pub parameters: LatentDsParameters,
    /// The loss before training.
    pub initial_loss: f64,
    /// The final loss.
    pub loss: f64,
    /// Samples used.
    pub samples: usize,
}

/// The fixed (untrained) part of psi: rotations, frequencies and phases.
struct Features {
    rotations: Vec<f64>,
    frequencies: Vec<DMatrix<f64>>,
    phases: Vec<DMatrix<f64>>,
}

/// A standard normal sample (Box-Muller).
fn normal(rng: &mut SplitMix64) -> f64 {
    let u = 1.0 - rng.uniform();
    let v = rng.uniform();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn features(settings: &LatentSettings) -> Features {
    let mut rng = SplitMix64::new(settings.seed);
    let (mut rotations, mut frequencies, mut phases) = (vec![], vec![], vec![]);
    for _ in 0..settings.layers {
        rotations.push(std::f64::consts::PI * rng.uniform());
        let f = settings.features;
        frequencies.push(DMatrix::from_fn(f, 1, |_, _| {
            settings.frequency_scale * normal(&mut rng)
        }));
        phases.push(DMatrix::from_fn(f, 1, |_, _| {
            std::f64::consts::TAU * rng.uniform()
        }));
    }
    Features {
        rotations,
        frequencies,
        phases,
    }
}

/// Trainable parameters, in order: per layer w (1 x F) and c (1 x 1), then ln D_0, ln D_1.
fn init_params(settings: &LatentSettings, data: &NodeData) -> Vec<DMatrix<f64>> {
    let mut out = Vec::new();
    for _ in 0..settings.layers {
        out.push(DMatrix::zeros(1, settings.features));
        out.push(DMatrix::zeros(1, 1));
    }
    // With Phi a rotation, the unit-speed model moves at 1 / D: start at the mean speed.
    let log_d = match settings.dynamics {
        LatentDynamics::UnitSpeed { .. } => {
            let b = data.velocities.ncols() as f64;
            let mean_speed = data.velocities.column_iter().map(|v| v.norm()).sum::<f64>() / b;
            -mean_speed.max(1e-12).ln()
        }
        LatentDynamics::Exponential { .. } => 0.0,
    };
    out.push(DMatrix::from_element(1, 1, log_d));
    out.push(DMatrix::from_element(1, 1, log_d));
    out
}

/// Phi(z) and dPhi/dz of the batch (rows u, v; Jacobian rows j[r][k]) on the tape.
fn chain_on_tape(
    tape: &mut Tape,
    fixed: &Features,
    vars: &[Var],
    z: (Var, Var),
    batch: usize,
    with_jacobian: bool,
) -> ([Var; 2], [[Var; 2]; 2]) {
    let ones = tape.leaf(DMatrix::from_element(1, batch, 1.0));
    let zeros = tape.leaf(DMatrix::zeros(1, batch));
    let mut p = [z.0, z.1];
    let mut j = [[ones, zeros], [zeros, ones]];
    let rotate = |tape: &mut Tape, a: Var, b: Var, c: f64, s: f64| {
        let ac = tape.scale(a, c);
        let bs = tape.scale(b, -s);
        let as_ = tape.scale(a, s);
        let bc = tape.scale(b, c);
        (tape.add(ac, bs), tape.add(as_, bc))
    };
    for (k, &theta) in fixed.rotations.iter().enumerate() {
        let (s, c) = theta.sin_cos();
        let (a, b) = rotate(tape, p[0], p[1], c, s);
        p = [a, b];
        if with_jacobian {
            for col in 0..2 {
                let (a, b) = rotate(tape, j[0][col], j[1][col], c, s);
                j[0][col] = a;
                j[1][col] = b;
            }
        }
        let (u, o) = (k % 2, 1 - k % 2);
        let (w, slope) = (vars[2 * k], vars[2 * k + 1]);
        let omega = tape.leaf(fixed.frequencies[k].clone());
        let beta = tape.leaf(fixed.phases[k].clone());
        let arg = tape.matmul(omega, p[o]);
        let arg = tape.add_column(arg, beta);
        let cos = tape.map(arg, Map::Cos);
        let t = tape.matmul(w, cos);
        let lin = tape.matmul(slope, p[o]);
        let t = tape.add(t, lin);
        p[u] = tape.add(p[u], t);
        if with_jacobian {
            let sin = tape.map(arg, Map::Sin);
            let omega_row = tape.leaf(fixed.frequencies[k].transpose());
            let w_omega = tape.mul(w, omega_row);
            let dt = tape.matmul(w_omega, sin);
            let dt = tape.scale(dt, -1.0);
            let c_row = tape.matmul(slope, ones);
            let dt = tape.add(dt, c_row);
            for col in 0..2 {
                let shear = tape.mul(dt, j[o][col]);
                j[u][col] = tape.add(j[u][col], shear);
            }
        }
    }
    (p, j)
}

/// The model's velocity z_dot (normalised) on the batch `states` (2 x B): rows (z_dot_0,
/// z_dot_1), and the parameters' variables.
fn velocity_on_tape(
    tape: &mut Tape,
    fixed: &Features,
    params: &[DMatrix<f64>],
    settings: &LatentSettings,
    states: &DMatrix<f64>,
) -> ([Var; 2], Vec<Var>) {
    let vars: Vec<Var> = params.iter().map(|p| tape.leaf(p.clone())).collect();
    let b = states.ncols();
    let z0 = tape.leaf(states.rows(0, 1).into_owned());
    let z1 = tape.leaf(states.rows(1, 1).into_owned());
    let (phi, j) = chain_on_tape(tape, fixed, &vars, (z0, z1), b, true);
    let o0 = tape.leaf(DMatrix::zeros(1, 1));
    let o1 = tape.leaf(DMatrix::zeros(1, 1));
    let (phi0, _) = chain_on_tape(tape, fixed, &vars, (o0, o1), 1, false);
    let n = vars.len();
    let mut g = [phi[0]; 2];
    let mut inv_d = [phi[0]; 2];
    for r in 0..2 {
        let log_d = vars[n - 2 + r];
        let d = tape.map(log_d, Map::Exp);
        let neg = tape.scale(log_d, -1.0);
        inv_d[r] = tape.map(neg, Map::Exp);
        let off = tape.scale(phi0[r], -1.0);
        let centred = tape.add_column(phi[r], off);
        g[r] = tape.matmul(d, centred);
    }
    // y_dot.
    let ydot = match settings.dynamics {
        LatentDynamics::UnitSpeed { core_radius } => {
            // y_dot = -y / max(||y||, c), max(r, c) = c + relu(r - c).
            let a = tape.mul(g[0], g[0]);
            let bb = tape.mul(g[1], g[1]);
            let r2 = tape.add(a, bb);
            let r2 = tape.offset(r2, 1e-300);
            let r = tape.map(r2, Map::Sqrt);
            let r = tape.offset(r, -core_radius);
            let r = tape.map(r, Map::Relu);
            let r = tape.offset(r, core_radius.max(1e-150));
            let q0 = tape.div(g[0], r);
            let q1 = tape.div(g[1], r);
            [tape.scale(q0, -1.0), tape.scale(q1, -1.0)]
        }
        LatentDynamics::Exponential { rate } => [tape.scale(g[0], -rate), tape.scale(g[1], -rate)],
    };
    // z_dot = adj(J_Phi) D^-1 y_dot (det J_Phi = 1).
    let h0 = tape.matmul(inv_d[0], ydot[0]);
    let h1 = tape.matmul(inv_d[1], ydot[1]);
    let a = tape.mul(j[1][1], h0);
    let bb = tape.mul(j[0][1], h1);
    let v0 = tape.sub(a, bb);
    let a = tape.mul(j[0][0], h1);
    let bb = tape.mul(j[1][0], h0);
    let v1 = tape.sub(a, bb);
    ([v0, v1], vars)
}

fn loss_on_tape(
    tape: &mut Tape,
    fixed: &Features,
    params: &[DMatrix<f64>],
    settings: &LatentSettings,
    data: &NodeData,
    speed2: f64,
) -> (Var, Vec<Var>) {
    let ([v0, v1], vars) = velocity_on_tape(tape, fixed, params, settings, &data.states);
    let mut total = None;
    for (r, v) in [v0, v1].into_iter().enumerate() {
        let target = tape.leaf(data.velocities.rows(r, 1).into_owned());
        let e = tape.sub(v, target);
        let e2 = tape.mul(e, e);
        let s = tape.sum(e2);
        total = Some(match total {
            None => s,
            Some(t) => tape.add(t, s),
        });
    }
    let total = total.unwrap_or(v0);
    let b = data.states.ncols() as f64;
    (tape.scale(total, 1.0 / (b * speed2)), vars)
}

fn export(
    fixed: &Features,
    params: &[DMatrix<f64>],
    settings: &LatentSettings,
    attractor: &Vector2<f64>,
    scale: f64,
) -> LatentDsParameters {
    let layers = (0..settings.layers)
        .map(|k| CouplingParameters {
            rotation: fixed.rotations[k],
            updates: k % 2,
            frequencies: fixed.frequencies[k].as_slice().to_vec(),
            phases: fixed.phases[k].as_slice().to_vec(),
            weights: params[2 * k].as_slice().to_vec(),
            slope: params[2 * k + 1][(0, 0)],
        })
        .collect();
    let n = params.len();
    LatentDsParameters {
        bijection: BijectionParameters {
            attractor: attractor.as_slice().to_vec(),
            scale,
            layers,
            latent_scales: vec![params[n - 2][(0, 0)].exp(), params[n - 1][(0, 0)].exp()],
        },
        dynamics: settings.dynamics,
    }
}

fn validate(settings: &LatentSettings) -> Result<(), Error> {
    check_count("layers", settings.layers, 1, MAX_COUPLING_LAYERS)?;
    check_count("features", settings.features, 1, MAX_FEATURES)?;
    check_positive("frequency_scale", settings.frequency_scale)?;
    check_positive("learning_rate", settings.learning_rate)?;
    match settings.dynamics {
        LatentDynamics::Exponential { rate } => check_positive("latent decay rate", rate)?,
        LatentDynamics::UnitSpeed { core_radius } => {
            crate::error::check_non_negative("latent core radius", core_radius)?
        }
    }
    check_count(
        "iterations",
        settings.iterations,
        0,
        MAX_TRAINING_ITERATIONS,
    )?;
    check_count("stride", settings.stride, 1, usize::MAX)
}

/// Fits the latent-space DS to demonstrations converging to `attractor` by velocity matching:
/// full-batch Adam on mean ||J_psi^-1 y_dot(psi(x)) - x_dot||^2 / mean ||x_dot||^2 over every
/// `stride`-th sample (paper, Sec. "Latent-Space DS"; docs/math.md, "Latent-space DS"). The
/// random features, rotations and initialisation come from `settings.seed` only, so a seed gives
/// the same model. The result is stable by construction (`ds_models::LatentDs`).
pub fn fit_latent_ds(
    demonstrations: &[Trajectory],
    attractor: Vector2<f64>,
    settings: &LatentSettings,
    progress: &mut dyn FnMut(LatentProgress),
) -> Result<LatentFit, Error> {
    validate(settings)?;
    if !attractor.iter().all(|a| a.is_finite()) {
        return Err(Error::NotFinite { what: "attractor" });
    }
    let data = prepare(demonstrations, &attractor, settings.stride)?;
    let speed2 = data.velocities.norm_squared() / data.velocities.ncols() as f64;
    if !(speed2.is_finite() && speed2 > 0.0) {
        return Err(Error::InvalidSetting {
            what: "demonstrations",
            reason: "every demonstrated velocity is zero",
        });
    }
    let fixed = features(settings);
    let mut params = init_params(settings, &data);
    let initial_loss = {
        let mut tape = Tape::new();
        let (l, _) = loss_on_tape(&mut tape, &fixed, &params, settings, &data, speed2);
        tape.value(l)[(0, 0)]
    };
    let loss = train(
        &mut params,
        settings.iterations,
        settings.learning_rate,
        "latent DS training loss",
        |all| {
            let mut tape = Tape::new();
            let (l, vars) = loss_on_tape(&mut tape, &fixed, all, settings, &data, speed2);
            (tape, l, vars)
        },
        |_| {},
        &mut |iteration, loss| progress(LatentProgress { iteration, loss }),
    )?;
    let parameters = export(&fixed, &params, settings, &attractor, data.scale);
    let ds = LatentDs::new(parameters.clone()).map_err(Error::Uncertified)?;
    Ok(LatentFit {
        ds,
        parameters,
        initial_loss,
        loss,
        samples: data.states.ncols(),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ds_models::DynamicalSystem;

    fn settings(dynamics: LatentDynamics) -> LatentSettings {
        LatentSettings {
            layers: 3,
            features: 4,
            dynamics,
            ..LatentSettings::default()
        }
    }

    fn data() -> NodeData {
        let mut rng = SplitMix64::new(3);
        NodeData {
            states: DMatrix::from_fn(2, 9, |_, _| 2.0 * rng.uniform() - 1.0),
            velocities: DMatrix::from_fn(2, 9, |_, _| 2.0 * rng.uniform() - 1.0),
            scale: 1.0,
        }
    }

    fn random_params(s: &LatentSettings, rng: &mut SplitMix64) -> Vec<DMatrix<f64>> {
        init_params(s, &data())
            .into_iter()
            .map(|p| p.map(|v| v + 0.3 * (2.0 * rng.uniform() - 1.0)))
            .collect()
    }

    #[test]
    fn loss_gradients_match_finite_differences() {
        for dynamics in [
            LatentDynamics::UnitSpeed { core_radius: 0.0 },
            LatentDynamics::UnitSpeed { core_radius: 0.5 },
            LatentDynamics::Exponential { rate: 0.8 },
        ] {
            let s = settings(dynamics);
            let fixed = features(&s);
            let d = data();
            let mut rng = SplitMix64::new(5);
            let params = random_params(&s, &mut rng);
            let loss = |p: &[DMatrix<f64>]| {
                let mut tape = Tape::new();
                let (l, _) = loss_on_tape(&mut tape, &fixed, p, &s, &d, 1.0);
                tape.value(l)[(0, 0)]
            };
            let mut tape = Tape::new();
            let (l, vars) = loss_on_tape(&mut tape, &fixed, &params, &s, &d, 1.0);
            let grads = tape.gradients(l);
            for (k, v) in vars.iter().enumerate() {
                for i in 0..params[k].len() {
                    let h = 1e-6;
                    let mut plus = params.clone();
                    plus[k][i] += h;
                    let mut minus = params.clone();
                    minus[k][i] -= h;
                    let fd = (loss(&plus) - loss(&minus)) / (2.0 * h);
                    let g = grads[v.index()][i];
                    assert!((fd - g).abs() < 1e-6 * (1.0 + g.abs()), "{k} {i}: {fd} {g}");
                }
            }
        }
    }

    #[test]
    fn tape_velocity_equals_the_exported_model() {
        for dynamics in [
            LatentDynamics::UnitSpeed { core_radius: 0.0 },
            LatentDynamics::UnitSpeed { core_radius: 0.5 },
            LatentDynamics::Exponential { rate: 0.8 },
        ] {
            let s = settings(dynamics);
            let fixed = features(&s);
            let mut rng = SplitMix64::new(6);
            let params = random_params(&s, &mut rng);
            let attractor = Vector2::new(0.3, -0.2);
            let scale = 0.5;
            let ds = LatentDs::new(export(&fixed, &params, &s, &attractor, scale)).unwrap();
            let d = data();
            let mut tape = Tape::new();
            let ([v0, v1], _) = velocity_on_tape(&mut tape, &fixed, &params, &s, &d.states);
            for c in 0..d.states.ncols() {
                let x = attractor + scale * Vector2::new(d.states[(0, c)], d.states[(1, c)]);
                let f = ds.velocity(&x) / scale;
                let t = Vector2::new(tape.value(v0)[(0, c)], tape.value(v1)[(0, c)]);
                assert!((f - t).norm() < 1e-9 * (1.0 + f.norm()), "{f} {t}");
            }
        }
    }
}
