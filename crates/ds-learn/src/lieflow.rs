//! Training the SE(3) LieFlow DS (paper, Sec. "SE(3) LieFlow on the Franka Arm"; after Urain et
//! al.'s stable Lie-group vector fields) by velocity matching on the goal chart
//! x_hat = Log(H_o^-1 H): the bijection psi of `ds_models::lieflow` and the latent rate alpha are
//! fitted so that x_hat_dot = J_psi(x_hat)^-1 (-alpha psi(x_hat)) matches the demonstrated chart
//! velocities (docs/math.md, "SE(3) LieFlow" and "LieFlow training").
//!
//! The conditioners t_k(b) = C_k b + W_k cos(Omega_k b + beta_k) are one-hidden-layer MLPs with a
//! cosine activation: C_k, W_k, Omega_k, beta_k are all trained (Omega_k and beta_k start as
//! random Fourier features); only the orthogonal mixings Q_k stay fixed from the seed. Whatever
//! the weights, the model is stable with its certificate (`ds_models::LieFlowDs`).

use crate::error::{check_count, check_positive};
use crate::lpv::check_demonstrations;
use crate::nn::{train, MAX_TRAINING_ITERATIONS};
use crate::rng::SplitMix64;
use crate::tape::{Map, Tape, Var};
use crate::{Error, Trajectory};
use ds_models::lieflow::{
    LieCouplingParameters, LieFlowDs, LieFlowParameters, MAX_LIE_FEATURES, MAX_LIE_LAYERS,
};
use nalgebra::{DMatrix, Isometry3, Matrix6, Translation3, UnitQuaternion, Vector6};

/// Settings of [`fit_lieflow`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LieFlowSettings {
    /// Coupling layers, 1 to `ds_models::lieflow::MAX_LIE_LAYERS`.
    pub layers: usize,
    /// Hidden units (cosine features) per conditioner, 1 to
    /// `ds_models::lieflow::MAX_LIE_FEATURES`.
    pub features: usize,
    /// Standard deviation of the initial frequencies (1 / normalised length: each block of the
    /// chart, translation and rotation, is divided by its largest norm over the samples), finite
    /// and > 0.
    pub frequency_scale: f64,
    /// Full-batch Adam steps, at most [`MAX_TRAINING_ITERATIONS`].
    pub iterations: usize,
    /// Adam's step size at the start (finite, > 0); it decays by cosine to 1% at the end.
    pub learning_rate: f64,
    /// Keep every `stride`-th sample of each demonstration (at least 1).
    pub stride: usize,
    /// Seed of the mixings and the initial features.
    pub seed: u64,
    /// lambda >= 0 (dimensionless): the weight of the slope penalty
    /// sum_k (||C_k||_F^2 + sum_j ||w_kj||^2 ||omega_kj||^2) added to the loss, which keeps the
    /// layers' slope bounds G_k, and with them the global Lipschitz bounds of psi and psi^-1 that
    /// the certificate and the value function's window bounds use, small (docs/math.md,
    /// "LieFlow training"); 0 turns it off.
    pub slope_penalty: f64,
}

impl Default for LieFlowSettings {
    /// The setting of the committed CLFD weights (`fixtures/models/lieflow_<skill>.json`): 8
    /// layers of 16 features, frequency scale 1, 3000 Adam steps from 5e-3, stride 20 (450
    /// samples of a 9 x 1000 skill), seed 7, slope penalty 0.1.
    fn default() -> Self {
        Self {
            layers: 8,
            features: 16,
            frequency_scale: 1.0,
            iterations: 3000,
            learning_rate: 5e-3,
            stride: 20,
            seed: 7,
            slope_penalty: 0.1,
        }
    }
}

impl LieFlowSettings {
    /// These settings with [`LieFlowSettings::layers`] set to `layers`.
    pub fn with_layers(mut self, layers: usize) -> Self {
        self.layers = layers;
        self
    }
    /// These settings with [`LieFlowSettings::features`] set to `features`.
    pub fn with_features(mut self, features: usize) -> Self {
        self.features = features;
        self
    }
    /// These settings with [`LieFlowSettings::frequency_scale`] set to `frequency_scale`.
    pub fn with_frequency_scale(mut self, frequency_scale: f64) -> Self {
        self.frequency_scale = frequency_scale;
        self
    }
    /// These settings with [`LieFlowSettings::iterations`] set to `iterations`.
    pub fn with_iterations(mut self, iterations: usize) -> Self {
        self.iterations = iterations;
        self
    }
    /// These settings with [`LieFlowSettings::learning_rate`] set to `learning_rate`.
    pub fn with_learning_rate(mut self, learning_rate: f64) -> Self {
        self.learning_rate = learning_rate;
        self
    }
    /// These settings with [`LieFlowSettings::stride`] set to `stride`.
    pub fn with_stride(mut self, stride: usize) -> Self {
        self.stride = stride;
        self
    }
    /// These settings with [`LieFlowSettings::seed`] set to `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// These settings with [`LieFlowSettings::slope_penalty`] set to `slope_penalty`.
    pub fn with_slope_penalty(mut self, slope_penalty: f64) -> Self {
        self.slope_penalty = slope_penalty;
        self
    }
}

/// Progress of [`fit_lieflow`]: Adam steps done and the loss after them (mean squared velocity
/// error over the mean squared demonstrated speed, in normalised chart units); reported before
/// the first step, every 100 steps and after the last.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LieFlowProgress {
    /// Adam steps done.
    pub iteration: usize,
    /// The loss after them.
    pub loss: f64,
}

/// A trained LieFlow DS.
#[derive(Clone, Debug)]
pub struct LieFlowFit {
    /// The model.
    pub ds: LieFlowDs,
    /// Its weights (the JSON export).
    pub parameters: LieFlowParameters,
    /// The loss before training.
    pub initial_loss: f64,
    /// The final loss.
    pub loss: f64,
    /// Samples used.
    pub samples: usize,
}

/// The largest rotation angle (rad) a chart sample may have: the chart Log(H_o^-1 H) is cut
/// where the angle reaches pi (docs/math.md, "SE(3) charts"), and a demonstration near the cut
/// would give jumps, not velocities.
pub const MAX_CHART_ANGLE: f64 = 0.9 * std::f64::consts::PI;

/// The goal pose H_o of pose demonstrations: the mean of their final poses (positions averaged;
/// the unit quaternions sign-aligned to the first and averaged, then normalised: the chordal
/// mean, exact for equal rotations). An empty list is [`Error::TooFewSamples`], an empty
/// demonstration [`Error::DemonstrationTooShort`], non-finite final poses [`Error::NotFinite`],
/// quaternions that cancel (no mean) [`Error::InvalidSetting`].
pub fn goal_pose(demonstrations: &[Vec<Isometry3<f64>>]) -> Result<Isometry3<f64>, Error> {
    let mut finals = Vec::with_capacity(demonstrations.len());
    for (k, d) in demonstrations.iter().enumerate() {
        match d.last() {
            Some(pose) => finals.push(*pose),
            None => {
                return Err(Error::DemonstrationTooShort {
                    demonstration: k,
                    samples: 0,
                    needed: 1,
                })
            }
        }
    }
    let Some(first) = finals.first() else {
        return Err(Error::TooFewSamples {
            what: "goal pose (demonstrations)",
            needed: 1,
            found: 0,
        });
    };
    let q0 = first.rotation.into_inner();
    let mut q = nalgebra::Quaternion::new(0.0, 0.0, 0.0, 0.0);
    let mut t = nalgebra::Vector3::zeros();
    for pose in &finals {
        let qi = pose.rotation.into_inner();
        q += if qi.dot(&q0) < 0.0 { -qi } else { qi };
        t += pose.translation.vector;
    }
    let n = finals.len() as f64;
    if !(t.iter().all(|v| v.is_finite()) && q.coords.iter().all(|v| v.is_finite())) {
        return Err(Error::NotFinite {
            what: "final poses of the demonstrations",
        });
    }
    if q.norm() <= 1e-6 * n {
        return Err(Error::InvalidSetting {
            what: "final poses of the demonstrations",
            reason: "their orientations have no mean (they cancel)",
        });
    }
    Ok(Isometry3::from_parts(
        Translation3::from(t / n),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// Pose demonstrations as chart trajectories x_hat = Log(H_o^-1 H) (translation first, m; then
/// the rotation vector, rad) sampled `dt` seconds apart, with velocities by central differences
/// in the chart ([`Trajectory::from_positions`]). A sample whose rotation angle relative to the
/// goal exceeds [`MAX_CHART_ANGLE`] is [`Error::OutOfRange`] (the chart is cut at pi); non-finite
/// poses are [`Error::NonFiniteSample`].
pub fn chart_trajectories(
    goal: &Isometry3<f64>,
    demonstrations: &[Vec<Isometry3<f64>>],
    dt: f64,
) -> Result<Vec<Trajectory<6>>, Error> {
    check_positive("dt", dt)?;
    let inverse = goal.inverse();
    let mut out = Vec::with_capacity(demonstrations.len());
    for (k, d) in demonstrations.iter().enumerate() {
        let mut xs = Vec::with_capacity(d.len());
        for (i, pose) in d.iter().enumerate() {
            let x = se3::log(&(inverse * pose));
            if !x.iter().all(|v| v.is_finite()) {
                return Err(Error::NonFiniteSample {
                    demonstration: k,
                    sample: i,
                    quantity: "pose",
                    value: x.iter().copied().collect(),
                });
            }
            let angle = x.fixed_rows::<3>(3).norm();
            if angle > MAX_CHART_ANGLE {
                return Err(Error::OutOfRange {
                    what: "rotation from the goal pose of a demonstration sample (rad)",
                    value: angle,
                    expected: "at most 0.9 pi (the goal chart is cut at pi)",
                });
            }
            xs.push(x);
        }
        out.push(Trajectory::from_positions(xs, dt));
    }
    Ok(out)
}

/// The samples in normalised chart units: z = S^-1 x_hat, z_dot = S^-1 x_hat_dot (6 x B each).
struct ChartData {
    states: DMatrix<f64>,
    velocities: DMatrix<f64>,
    /// S's six entries: the largest translation norm (m) three times, the largest rotation norm
    /// (rad) three times.
    scales: [f64; 6],
}

/// The smallest block scale (m or rad): a block that barely moves is not blown up.
const MIN_SCALE: f64 = 1e-3;

fn prepare(demonstrations: &[Trajectory<6>], stride: usize) -> Result<ChartData, Error> {
    check_demonstrations(demonstrations)?;
    let mut xs = Vec::new();
    let mut vs = Vec::new();
    for d in demonstrations {
        let n = d.positions.len();
        for i in (0..n.saturating_sub(1)).step_by(stride.max(1)) {
            xs.push(d.positions[i]);
            vs.push(d.velocities[i]);
        }
    }
    if xs.len() < 10 {
        return Err(Error::TooFewSamples {
            what: "the LieFlow DS",
            needed: 10,
            found: xs.len(),
        });
    }
    let block = |x: &Vector6<f64>, k: usize| x.fixed_rows::<3>(3 * k).norm();
    let st = xs.iter().map(|x| block(x, 0)).fold(0.0, f64::max);
    let sr = xs.iter().map(|x| block(x, 1)).fold(0.0, f64::max);
    if !(st.is_finite() && sr.is_finite()) {
        return Err(Error::Overflow {
            step: "LieFlow data scales",
        });
    }
    if st <= 0.0 && sr <= 0.0 {
        return Err(Error::InvalidSetting {
            what: "demonstrations",
            reason: "every sample sits on the goal pose",
        });
    }
    let scales: [f64; 6] = std::array::from_fn(|k| if k < 3 { st } else { sr }.max(MIN_SCALE));
    let b = xs.len();
    Ok(ChartData {
        states: DMatrix::from_fn(6, b, |r, c| xs[c][r] / scales[r]),
        velocities: DMatrix::from_fn(6, b, |r, c| vs[c][r] / scales[r]),
        scales,
    })
}

/// A standard normal sample (Box-Muller).
fn normal(rng: &mut SplitMix64) -> f64 {
    let u = 1.0 - rng.uniform();
    let v = rng.uniform();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A random orthogonal 6 x 6 matrix: the Q factor of a standard normal matrix, with the signs
/// fixed so that R has a positive diagonal.
fn random_orthogonal(rng: &mut SplitMix64) -> Matrix6<f64> {
    let m = Matrix6::from_fn(|_, _| normal(rng));
    let qr = m.qr();
    let (q, r) = (qr.q(), qr.r());
    let mut q = q;
    for c in 0..6 {
        if r[(c, c)] < 0.0 {
            q.column_mut(c).neg_mut();
        }
    }
    q
}

/// Per layer, in order: omega columns (3 vars, F x 1), beta (F x 1), W rows (3 vars, 1 x F),
/// C entries (9 vars, 1 x 1, row-major); then ln alpha (1 x 1).
const VARS_PER_LAYER: usize = 16;

fn init_params(
    settings: &LieFlowSettings,
    data: &ChartData,
    rng: &mut SplitMix64,
) -> Vec<DMatrix<f64>> {
    let f = settings.features;
    let mut out = Vec::new();
    for _ in 0..settings.layers {
        for _ in 0..3 {
            out.push(DMatrix::from_fn(f, 1, |_, _| {
                settings.frequency_scale * normal(rng)
            }));
        }
        out.push(DMatrix::from_fn(f, 1, |_, _| {
            std::f64::consts::TAU * rng.uniform()
        }));
        for _ in 0..3 {
            out.push(DMatrix::zeros(1, f));
        }
        for _ in 0..9 {
            out.push(DMatrix::zeros(1, 1));
        }
    }
    // With every shift zero, psi is orthogonal (up to S) and the field is -alpha x_hat: start
    // from the least-squares rate -<z_dot, z> / <z, z>, at least 1e-3 1/s.
    let zz = data.states.norm_squared();
    let vz = data.states.dot(&data.velocities);
    let alpha = if zz > 0.0 { -vz / zz } else { 1.0 };
    out.push(DMatrix::from_element(1, 1, alpha.max(1e-3).ln()));
    out
}

/// z <- Q z on the rows.
fn mix_rows(tape: &mut Tape, q: &Matrix6<f64>, z: &[Var; 6], transpose: bool) -> [Var; 6] {
    std::array::from_fn(|r| {
        let entry = |c: usize| if transpose { q[(c, r)] } else { q[(r, c)] };
        let mut s = tape.scale(z[0], entry(0));
        for (c, &zc) in z.iter().enumerate().skip(1) {
            let t = tape.scale(zc, entry(c));
            s = tape.add(s, t);
        }
        s
    })
}

/// The conditioner's argument Omega b + beta (F x B) from rows b_0..b_2.
fn argument(tape: &mut Tape, layer: &[Var], b: &[Var]) -> Var {
    let mut arg = tape.matmul(layer[0], b[0]);
    for c in 1..3 {
        let t = tape.matmul(layer[c], b[c]);
        arg = tape.add(arg, t);
    }
    tape.add_column(arg, layer[3])
}

/// Row r of C b, with C's entries 1 x 1 variables.
fn linear_row(tape: &mut Tape, layer: &[Var], r: usize, b: &[Var]) -> Var {
    let mut s = tape.matmul(layer[7 + 3 * r], b[0]);
    for c in 1..3 {
        let t = tape.matmul(layer[7 + 3 * r + c], b[c]);
        s = tape.add(s, t);
    }
    s
}

/// Phi(z) on the tape, with each layer's cosine argument Omega_k b_k + beta_k (for the
/// pull-back, whose T'_k depends on b_k through it only).
fn chain_on_tape(
    tape: &mut Tape,
    mixings: &[Matrix6<f64>],
    vars: &[Var],
    z: [Var; 6],
) -> ([Var; 6], Vec<Var>) {
    let mut z = z;
    let mut arguments = Vec::with_capacity(mixings.len());
    for (k, q) in mixings.iter().enumerate() {
        let layer = &vars[VARS_PER_LAYER * k..VARS_PER_LAYER * (k + 1)];
        z = mix_rows(tape, q, &z, false);
        let b = [z[3], z[4], z[5]];
        let arg = argument(tape, layer, &b);
        let cos = tape.map(arg, Map::Cos);
        for r in 0..3 {
            let t = tape.matmul(layer[4 + r], cos);
            let lin = linear_row(tape, layer, r, &b);
            let t = tape.add(t, lin);
            z[r] = tape.add(z[r], t);
        }
        arguments.push(arg);
    }
    (z, arguments)
}

/// The model's normalised chart velocity z_dot = J_Phi(z)^-1 (-alpha psi) on the batch
/// `states` (6 x B), and the parameters' variables.
fn velocity_on_tape(
    tape: &mut Tape,
    mixings: &[Matrix6<f64>],
    params: &[DMatrix<f64>],
    states: &DMatrix<f64>,
) -> ([Var; 6], Vec<Var>) {
    let vars: Vec<Var> = params.iter().map(|p| tape.leaf(p.clone())).collect();
    let layers = mixings.len();
    let z: [Var; 6] = std::array::from_fn(|r| tape.leaf(states.rows(r, 1).into_owned()));
    let (phi, saved) = chain_on_tape(tape, mixings, &vars, z);
    let zero: [Var; 6] = std::array::from_fn(|_| tape.leaf(DMatrix::zeros(1, 1)));
    let (phi0, _) = chain_on_tape(tape, mixings, &vars, zero);
    let alpha = tape.map(vars[VARS_PER_LAYER * layers], Map::Exp);
    // v = -alpha (Phi(z) - Phi(0)).
    let mut v: [Var; 6] = std::array::from_fn(|r| {
        let off = tape.scale(phi0[r], -1.0);
        let centred = tape.add_column(phi[r], off);
        let scaled = tape.matmul(alpha, centred);
        tape.scale(scaled, -1.0)
    });
    // Pull back through each layer in reverse: v_a -= T'(b) v_b, then v <- Q^T v.
    for k in (0..layers).rev() {
        let layer = &vars[VARS_PER_LAYER * k..VARS_PER_LAYER * (k + 1)];
        let arg = saved[k];
        let vb = [v[3], v[4], v[5]];
        let mut ov = tape.matmul(layer[0], vb[0]);
        for c in 1..3 {
            let t = tape.matmul(layer[c], vb[c]);
            ov = tape.add(ov, t);
        }
        let sin = tape.map(arg, Map::Sin);
        let p = tape.mul(sin, ov);
        for r in 0..3 {
            let lin = linear_row(tape, layer, r, &vb);
            let wp = tape.matmul(layer[4 + r], p);
            let d = tape.sub(lin, wp);
            v[r] = tape.sub(v[r], d);
        }
        v = mix_rows(tape, &mixings[k], &v, true);
    }
    (v, vars)
}

fn loss_on_tape(
    tape: &mut Tape,
    mixings: &[Matrix6<f64>],
    params: &[DMatrix<f64>],
    data: &ChartData,
    speed2: f64,
    penalty: f64,
) -> (Var, Vec<Var>) {
    let (v, vars) = velocity_on_tape(tape, mixings, params, &data.states);
    let mut total: Option<Var> = None;
    for (r, &vr) in v.iter().enumerate() {
        let target = tape.leaf(data.velocities.rows(r, 1).into_owned());
        let e = tape.sub(vr, target);
        let e2 = tape.mul(e, e);
        let s = tape.sum(e2);
        total = Some(match total {
            None => s,
            Some(t) => tape.add(t, s),
        });
    }
    let total = total.unwrap_or(v[0]);
    let b = data.states.ncols() as f64;
    let fit = tape.scale(total, 1.0 / (b * speed2));
    if penalty <= 0.0 {
        return (fit, vars);
    }
    // lambda sum_k (||C_k||_F^2 + sum_j ||w_kj||^2 ||omega_kj||^2): a smooth stand-in for the
    // slope bounds G_k whose product is the global Lipschitz bound (docs/math.md, "LieFlow
    // training").
    let mut slopes = fit;
    let mut first = true;
    for layer in vars.chunks_exact(VARS_PER_LAYER) {
        let sq = |tape: &mut Tape, a: Var| tape.mul(a, a);
        let mut osq = sq(tape, layer[0]);
        for &o in &layer[1..3] {
            let t = sq(tape, o);
            osq = tape.add(osq, t);
        }
        let mut wsq = sq(tape, layer[4]);
        for &w in &layer[5..7] {
            let t = sq(tape, w);
            wsq = tape.add(wsq, t);
        }
        let mut term = tape.matmul(wsq, osq);
        for &c in &layer[7..16] {
            let t = sq(tape, c);
            term = tape.add(term, t);
        }
        slopes = if first { term } else { tape.add(slopes, term) };
        first = false;
    }
    let scaled = tape.scale(slopes, penalty);
    (tape.add(fit, scaled), vars)
}

fn export(
    mixings: &[Matrix6<f64>],
    params: &[DMatrix<f64>],
    scales: &[f64; 6],
) -> LieFlowParameters {
    let layers = mixings
        .iter()
        .enumerate()
        .map(|(k, q)| {
            let p = &params[VARS_PER_LAYER * k..VARS_PER_LAYER * (k + 1)];
            let f = p[3].nrows();
            LieCouplingParameters {
                mixing: (0..36).map(|i| q[(i / 6, i % 6)]).collect(),
                frequencies: (0..3 * f).map(|i| p[i % 3][(i / 3, 0)]).collect(),
                phases: p[3].as_slice().to_vec(),
                weights: (0..3 * f).map(|i| p[4 + i / f][(0, i % f)]).collect(),
                linear: (0..9).map(|i| p[7 + i][(0, 0)]).collect(),
            }
        })
        .collect();
    LieFlowParameters {
        attractor: vec![0.0; 6],
        scales: scales.to_vec(),
        layers,
        rate: params[params.len() - 1][(0, 0)].exp(),
    }
}

fn validate(settings: &LieFlowSettings) -> Result<(), Error> {
    check_count("layers", settings.layers, 1, MAX_LIE_LAYERS)?;
    check_count("features", settings.features, 1, MAX_LIE_FEATURES)?;
    check_positive("frequency_scale", settings.frequency_scale)?;
    check_positive("learning_rate", settings.learning_rate)?;
    crate::error::check_non_negative("slope_penalty", settings.slope_penalty)?;
    check_count(
        "iterations",
        settings.iterations,
        0,
        MAX_TRAINING_ITERATIONS,
    )?;
    check_count("stride", settings.stride, 1, usize::MAX)
}

/// Fits the LieFlow DS to chart demonstrations converging to the goal chart's origin
/// (x_hat = 0, the goal pose H_o; see [`goal_pose`] and [`chart_trajectories`]) by velocity
/// matching: full-batch Adam on mean ||J_Phi^-1 (-alpha psi) - S^-1 x_hat_dot||^2 / mean
/// ||S^-1 x_hat_dot||^2 over every `stride`-th sample, in the normalised chart z = S^-1 x_hat
/// (docs/math.md, "LieFlow training"). The mixings and initial features come from
/// `settings.seed` only, so a seed gives the same model. The result is stable by construction.
pub fn fit_lieflow(
    demonstrations: &[Trajectory<6>],
    settings: &LieFlowSettings,
    progress: &mut dyn FnMut(LieFlowProgress),
) -> Result<LieFlowFit, Error> {
    validate(settings)?;
    let data = prepare(demonstrations, settings.stride)?;
    let speed2 = data.velocities.norm_squared() / data.velocities.ncols() as f64;
    if !(speed2.is_finite() && speed2 > 0.0) {
        return Err(Error::InvalidSetting {
            what: "demonstrations",
            reason: "every demonstrated velocity is zero",
        });
    }
    let mut rng = SplitMix64::new(settings.seed);
    let mixings: Vec<Matrix6<f64>> = (0..settings.layers)
        .map(|_| random_orthogonal(&mut rng))
        .collect();
    let mut params = init_params(settings, &data, &mut rng);
    let initial_loss = {
        let mut tape = Tape::new();
        let (l, _) = loss_on_tape(
            &mut tape,
            &mixings,
            &params,
            &data,
            speed2,
            settings.slope_penalty,
        );
        tape.value(l)[(0, 0)]
    };
    let loss = train(
        &mut params,
        settings.iterations,
        settings.learning_rate,
        "LieFlow training loss",
        |all| {
            let mut tape = Tape::new();
            let (l, vars) = loss_on_tape(
                &mut tape,
                &mixings,
                all,
                &data,
                speed2,
                settings.slope_penalty,
            );
            (tape, l, vars)
        },
        |_| {},
        &mut |iteration, loss| progress(LieFlowProgress { iteration, loss }),
    )?;
    let parameters = export(&mixings, &params, &data.scales);
    let ds = LieFlowDs::new(parameters.clone()).map_err(Error::Uncertified)?;
    Ok(LieFlowFit {
        ds,
        parameters,
        initial_loss,
        loss,
        samples: data.states.ncols(),
    })
}

fn pose_is_finite(pose: &Isometry3<f64>) -> bool {
    pose.translation.vector.iter().all(|v| v.is_finite())
        && pose.rotation.coords.iter().all(|v| v.is_finite())
}

/// Reproduction metrics of a LieFlow DS on pose demonstrations (see [`evaluate_lieflow`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseEvaluation {
    /// Mean over demonstrations of the mean position error (m) between the closed-form rollout
    /// from the demonstration's start and the demonstration, sample by sample in time.
    pub position_error: f64,
    /// The same for the orientation: the mean rotation angle between them (rad).
    pub orientation_error: f64,
    /// Mean over demonstrations of the DTW distance of the end-effector paths, both resampled to
    /// [`crate::evaluation::RESAMPLE`] points by arc length (m, mean per point).
    pub dtw: f64,
    /// The largest position error (m) from the goal pose over the demonstrations at the last
    /// sample time of each demonstration ((n - 1) dt).
    pub end_position: f64,
    /// The largest orientation error (rad) from the goal pose likewise.
    pub end_orientation: f64,
    /// The worst settling time (s) over the demonstrations: the first sample time after which
    /// the rollout stays within the tolerances of the goal pose, checked on the sample grid up to
    /// [`SETTLING_WINDOW`] times the demonstration's duration; +infinity where it is not within
    /// them by then.
    pub settling_time: f64,
}

impl PoseEvaluation {
    /// Whether every demonstration start settled at the goal pose within `seconds`.
    pub fn converged_within(&self, seconds: f64) -> bool {
        self.settling_time <= seconds
    }
}

/// How far (in multiples of a demonstration's duration) [`evaluate_lieflow`] follows the rollout
/// for the settling time.
pub const SETTLING_WINDOW: f64 = 20.0;

/// The reproduction of pose demonstrations (`dt` seconds apart) by the LieFlow DS on the goal
/// chart of `goal`: each demonstration's start pose is rolled out in closed form
/// (x_hat(t) = psi^-1(e^{-alpha t} psi(x_hat_0))) at the demonstration's sample times and
/// compared in position, orientation and DTW (the DTW compares the demonstrated path with the
/// rollout over the same duration, so it mixes path shape with timing); the rollout is followed
/// on, at the same sample period, for the settling time to within `position` (m) and
/// `orientation` (rad) of the goal. Empty or one-sample demonstrations, a bad `dt` or
/// tolerance, non-finite poses ([`Error::NonFiniteSample`], [`Error::NotFinite`]), a model whose
/// attractor is not the chart's origin, and a non-finite rollout are errors.
pub fn evaluate_lieflow(
    ds: &LieFlowDs,
    goal: &Isometry3<f64>,
    demonstrations: &[Vec<Isometry3<f64>>],
    dt: f64,
    position: f64,
    orientation: f64,
) -> Result<PoseEvaluation, Error> {
    check_positive("dt", dt)?;
    check_positive("position tolerance", position)?;
    check_positive("orientation tolerance", orientation)?;
    if demonstrations.is_empty() {
        return Err(Error::TooFewSamples {
            what: "evaluation (demonstrations)",
            needed: 1,
            found: 0,
        });
    }
    if !pose_is_finite(goal) {
        return Err(Error::NotFinite { what: "goal pose" });
    }
    if ds.bijection().attractor().norm() != 0.0 {
        return Err(Error::InvalidSetting {
            what: "LieFlow DS",
            reason: "its attractor is not the goal chart's origin (x_hat = 0, the goal pose)",
        });
    }
    for (k, d) in demonstrations.iter().enumerate() {
        if let Some(i) = d.iter().position(|pose| !pose_is_finite(pose)) {
            return Err(Error::NonFiniteSample {
                demonstration: k,
                sample: i,
                quantity: "pose",
                value: d[i]
                    .translation
                    .vector
                    .iter()
                    .chain(d[i].rotation.coords.iter())
                    .copied()
                    .collect(),
            });
        }
    }
    let inverse = goal.inverse();
    let (mut pos, mut ori, mut dtw_sum) = (0.0, 0.0, 0.0);
    let (mut end_p, mut end_r): (f64, f64) = (0.0, 0.0);
    let mut settling: f64 = 0.0;
    for (k, d) in demonstrations.iter().enumerate() {
        if d.len() < 2 {
            return Err(Error::DemonstrationTooShort {
                demonstration: k,
                samples: d.len(),
                needed: 2,
            });
        }
        let x0 = se3::log(&(inverse * d[0]));
        let y0 = ds.bijection().forward(&x0);
        let pose_at = |i: usize| -> Result<Isometry3<f64>, Error> {
            let x = ds.bijection().inverse(&ds.latent_flow(&y0, i as f64 * dt));
            if !x.iter().all(|v| v.is_finite()) {
                return Err(Error::ModelNotFinite {
                    demonstration: k,
                    state: x.iter().copied().collect(),
                    during: "the reproduction",
                });
            }
            Ok(goal * se3::exp(&x))
        };
        let mut model = Vec::with_capacity(d.len());
        let mut demo = Vec::with_capacity(d.len());
        let (mut p_sum, mut r_sum) = (0.0, 0.0);
        for (i, target) in d.iter().enumerate() {
            let pose = pose_at(i)?;
            p_sum += (pose.translation.vector - target.translation.vector).norm();
            r_sum += pose.rotation.angle_to(&target.rotation);
            model.push(pose.translation.vector);
            demo.push(target.translation.vector);
        }
        let n = d.len();
        pos += p_sum / n as f64;
        ori += r_sum / n as f64;
        let a = crate::evaluation::resample_by_arc_length(&demo, crate::evaluation::RESAMPLE)?;
        let b = crate::evaluation::resample_by_arc_length(&model, crate::evaluation::RESAMPLE)?;
        dtw_sum += crate::evaluation::dtw(&a, &b)?;
        let errors = |pose: &Isometry3<f64>| {
            (
                (pose.translation.vector - goal.translation.vector).norm(),
                pose.rotation.angle_to(&goal.rotation),
            )
        };
        let (ep, er) = errors(&pose_at(n - 1)?);
        end_p = end_p.max(ep);
        end_r = end_r.max(er);
        // The last sample outside the tolerances, over the settling window.
        let window = (SETTLING_WINDOW * (n - 1) as f64).ceil() as usize;
        let mut last_outside = None;
        for i in 0..=window {
            let (ep, er) = errors(&pose_at(i)?);
            if ep > position || er > orientation {
                last_outside = Some(i);
            }
        }
        let time = match last_outside {
            None => 0.0,
            Some(i) if i == window => f64::INFINITY,
            Some(i) => (i + 1) as f64 * dt,
        };
        settling = settling.max(time);
    }
    let m = demonstrations.len() as f64;
    Ok(PoseEvaluation {
        position_error: pos / m,
        orientation_error: ori / m,
        dtw: dtw_sum / m,
        end_position: end_p,
        end_orientation: end_r,
        settling_time: settling,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ds_models::DynamicalSystem;

    /// Synthetic chart data: two spiralling demonstrations of a known stable linear field.
    fn data() -> Vec<Trajectory<6>> {
        let a = Matrix6::from_fn(|r, c| {
            if r == c {
                -0.6
            } else if (r + 1) % 6 == c {
                0.4
            } else {
                0.0
            }
        });
        (0..2)
            .map(|k| {
                let mut x = Vector6::from_fn(|i, _| {
                    0.2 + 0.1 * (i + k) as f64 * if i % 2 == 0 { 1.0 } else { -1.0 }
                });
                let xs: Vec<Vector6<f64>> = (0..200)
                    .map(|_| {
                        let out = x;
                        x += 0.02 * (a * x);
                        out
                    })
                    .collect();
                Trajectory::from_positions(xs, 0.02)
            })
            .collect()
    }

    fn random_params(settings: &LieFlowSettings, d: &ChartData, seed: u64) -> Vec<DMatrix<f64>> {
        let mut rng = SplitMix64::new(seed);
        let mut p = init_params(settings, d, &mut rng);
        for m in &mut p {
            m.apply(|v| *v += 0.2 * normal(&mut rng));
        }
        p
    }

    #[test]
    fn loss_gradients_match_finite_differences() {
        let s = LieFlowSettings::default().with_layers(2).with_features(3);
        let d = prepare(&data(), 20).unwrap();
        let speed2 = d.velocities.norm_squared() / d.velocities.ncols() as f64;
        let mut rng = SplitMix64::new(5);
        let mixings: Vec<Matrix6<f64>> = (0..2).map(|_| random_orthogonal(&mut rng)).collect();
        let params = random_params(&s, &d, 9);
        let loss = |p: &[DMatrix<f64>]| {
            let mut tape = Tape::new();
            let (l, _) = loss_on_tape(&mut tape, &mixings, p, &d, speed2, 0.3);
            tape.value(l)[(0, 0)]
        };
        let mut tape = Tape::new();
        let (l, vars) = loss_on_tape(&mut tape, &mixings, &params, &d, speed2, 0.3);
        let grads = tape.gradients(l);
        let h = 1e-6;
        let mut checked = 0;
        for (k, v) in vars.iter().enumerate() {
            let g = &grads[v.index()];
            for i in 0..params[k].len() {
                let mut plus = params.clone();
                plus[k].as_mut_slice()[i] += h;
                let mut minus = params.clone();
                minus[k].as_mut_slice()[i] -= h;
                let fd = (loss(&plus) - loss(&minus)) / (2.0 * h);
                let an = g.as_slice()[i];
                assert!(
                    (fd - an).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "param {k}[{i}]: fd {fd} vs {an}"
                );
                checked += 1;
            }
        }
        assert!(checked > 50);
    }

    #[test]
    fn tape_velocity_equals_the_exported_model() {
        let s = LieFlowSettings::default().with_layers(3).with_features(4);
        let d = prepare(&data(), 20).unwrap();
        let mut rng = SplitMix64::new(11);
        let mixings: Vec<Matrix6<f64>> = (0..3).map(|_| random_orthogonal(&mut rng)).collect();
        let params = random_params(&s, &d, 13);
        let mut tape = Tape::new();
        let (v, _) = velocity_on_tape(&mut tape, &mixings, &params, &d.states);
        let ds = LieFlowDs::new(export(&mixings, &params, &d.scales)).unwrap();
        let mut worst: f64 = 0.0;
        for c in 0..d.states.ncols() {
            let x = Vector6::from_fn(|r, _| d.states[(r, c)] * d.scales[r]);
            let f = ds.velocity(&x);
            for r in 0..6 {
                let from_tape = tape.value(v[r])[(0, c)] * d.scales[r];
                worst = worst.max((from_tape - f[r]).abs() / (1.0 + f[r].abs()));
            }
        }
        assert!(worst < 1e-12, "{worst}");
        // The weights are not trivially zero (the test would be weak).
        assert!(ds.velocity(&Vector6::repeat(0.1)).norm() > 0.0);
    }

    #[test]
    fn training_lowers_the_loss_and_is_deterministic() {
        let s = LieFlowSettings::default()
            .with_layers(2)
            .with_features(4)
            .with_iterations(150)
            .with_stride(5)
            .with_learning_rate(1e-2);
        let mut reports = 0;
        let a = fit_lieflow(&data(), &s, &mut |_| reports += 1).unwrap();
        let b = fit_lieflow(&data(), &s, &mut |_| {}).unwrap();
        assert_eq!(a.parameters, b.parameters);
        assert!(
            a.loss < 0.5 * a.initial_loss,
            "{} -> {}",
            a.initial_loss,
            a.loss
        );
        assert!(reports >= 2);
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let s = LieFlowSettings::default().with_iterations(1);
        assert!(matches!(
            fit_lieflow(&data(), &s.with_layers(0), &mut |_| {}),
            Err(Error::CountOutOfRange { what: "layers", .. })
        ));
        assert!(matches!(
            fit_lieflow(&data(), &s.with_learning_rate(f64::NAN), &mut |_| {}),
            Err(Error::OutOfRange { .. })
        ));
        let mut bad = data();
        bad[1].positions[3][4] = f64::NAN;
        assert!(matches!(
            fit_lieflow(&bad, &s, &mut |_| {}),
            Err(Error::NonFiniteSample {
                demonstration: 1,
                sample: 3,
                ..
            })
        ));
        assert!(matches!(
            fit_lieflow(&[], &s, &mut |_| {}),
            Err(Error::TooFewSamples { .. })
        ));
        assert!(matches!(goal_pose(&[]), Err(Error::TooFewSamples { .. })));
        assert!(matches!(
            goal_pose(&[vec![]]),
            Err(Error::DemonstrationTooShort { .. })
        ));
        let goal = Isometry3::identity();
        let far = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.0, 0.0, 3.0)),
        );
        assert!(matches!(
            chart_trajectories(&goal, &[vec![goal, far]], 0.01),
            Err(Error::OutOfRange { .. })
        ));
        assert!(matches!(
            chart_trajectories(&goal, &[vec![goal]], 0.0),
            Err(Error::OutOfRange { what: "dt", .. })
        ));
    }

    /// A model with no layers: psi = S^-1 x, the chart field -alpha x_hat.
    fn straight(rate: f64, attractor: Vec<f64>) -> LieFlowDs {
        LieFlowDs::new(LieFlowParameters {
            attractor,
            scales: vec![1.0; 6],
            layers: vec![],
            rate,
        })
        .unwrap()
    }

    #[test]
    fn evaluation_of_a_model_on_its_own_rollouts() {
        let goal = Isometry3::from_parts(
            Translation3::new(0.4, -0.1, 0.3),
            UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.2, 0.5, -0.1)),
        );
        let ds = straight(1.0, vec![0.0; 6]);
        // A pure rotation: the position stays at the goal's, the angle decays as 0.8 e^{-t}.
        let x0 = Vector6::new(0.0, 0.0, 0.0, 0.8, 0.0, 0.0);
        let dt = 0.01;
        let demo: Vec<Isometry3<f64>> = (0..500)
            .map(|i| goal * se3::exp(&ds.flow(&x0, i as f64 * dt)))
            .collect();
        let e = evaluate_lieflow(&ds, &goal, std::slice::from_ref(&demo), dt, 0.01, 0.05).unwrap();
        assert!(
            e.position_error < 1e-12 && e.orientation_error < 1e-9 && e.dtw < 1e-9,
            "{e:?}"
        );
        // Settled when 0.8 e^{-t} <= 0.05: t = ln 16, to one sample.
        let t = 16f64.ln();
        assert!(
            e.settling_time >= t && e.settling_time <= t + dt + 1e-12,
            "{e:?}"
        );
        assert!(
            (e.end_orientation - 0.8 * (-4.99f64).exp()).abs() < 1e-9,
            "{e:?}"
        );
        assert!(e.converged_within(t + dt) && !e.converged_within(t - dt));
        // A tolerance the window (20 x 4.99 s) cannot reach: not settled.
        let never =
            evaluate_lieflow(&ds, &goal, std::slice::from_ref(&demo), dt, 0.01, 1e-60).unwrap();
        assert_eq!(never.settling_time, f64::INFINITY);
        // Bad input.
        let mut bad = demo.clone();
        bad[7].translation.vector.x = f64::NAN;
        assert!(matches!(
            evaluate_lieflow(&ds, &goal, &[bad], dt, 0.01, 0.05),
            Err(Error::NonFiniteSample {
                demonstration: 0,
                sample: 7,
                ..
            })
        ));
        assert!(matches!(
            evaluate_lieflow(
                &straight(1.0, vec![0.1; 6]),
                &goal,
                std::slice::from_ref(&demo),
                dt,
                0.01,
                0.05
            ),
            Err(Error::InvalidSetting { .. })
        ));
        assert!(matches!(
            evaluate_lieflow(&ds, &goal, &[demo[..1].to_vec()], dt, 0.01, 0.05),
            Err(Error::DemonstrationTooShort { .. })
        ));
        assert!(matches!(
            evaluate_lieflow(&ds, &goal, &[demo], dt, 0.0, 0.05),
            Err(Error::OutOfRange { .. })
        ));
    }

    #[test]
    fn the_goal_is_the_mean_final_pose_and_charts_round_trip() {
        let q = |z: f64| UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.1, 0.0, z));
        let p = |x: f64, z: f64| Isometry3::from_parts(Translation3::new(x, 0.2, 0.3), q(z));
        // Two demonstrations ending at rotations 0.2 and 0.4 about nearly the same axis, one of
        // them given with the opposite quaternion sign.
        let mut end = p(0.6, 0.4);
        end.rotation = UnitQuaternion::new_unchecked(-end.rotation.into_inner());
        let demos = vec![vec![p(0.0, 0.0), p(0.4, 0.2)], vec![p(0.1, 0.1), end]];
        let goal = goal_pose(&demos).unwrap();
        assert!((goal.translation.vector - nalgebra::Vector3::new(0.5, 0.2, 0.3)).norm() < 1e-15);
        assert!(goal.rotation.angle_to(&q(0.3)) < 1e-3);
        let charts = chart_trajectories(&goal, &demos, 0.5).unwrap();
        for (d, c) in demos.iter().zip(&charts) {
            for (pose, x) in d.iter().zip(&c.positions) {
                let back = goal * se3::exp(x);
                assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
                assert!(back.rotation.angle_to(&pose.rotation) < 1e-12);
            }
        }
    }
}
