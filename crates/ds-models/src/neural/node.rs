//! The stable Neural ODE of Manek and Kolter (2019), as the paper's Sec. "Neural ODE" uses it.

use super::{smooth_relu, Dense, Icnn, IcnnParameters, Mlp, MlpParameters, Real, MAX_WIDTH};
use crate::{DynamicalSystem, Error, LyapunovFunction, StabilityCertificate};
use nalgebra::{SMatrix, SVector};
use std::sync::Arc;

/// The weights and constants of a stable Neural ODE. The networks see the normalised state
/// x~ = (x - x*) / s; the velocity is x_dot = s f~(x~) (time is not rescaled).
///
/// - V_L(x) = sigma_d(g(x~) - g(0)) + eps ||x~||^2 with g the ICNN `lyapunov` and sigma_d the
///   smoothed ReLU: convex, V_L(x*) = 0, V_L >= eps ||x - x*||^2 / s^2.
/// - f^(x~) = net(x~) - net(0), the `nominal` network, zero at the attractor.
/// - f~ = f^ - grad V_L ReLU(grad V_L . f^ + alpha_L V_L) / ||grad V_L||^2, the projection that
///   makes grad V_L . f~ <= -alpha_L V_L hold everywhere (the CLF condition, Eq. node-clf).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StableNodeParameters {
    /// x* (state units), N entries.
    pub attractor: Vec<f64>,
    /// s > 0, the normalising length (state units).
    pub scale: f64,
    /// alpha_L > 0 (1/s), the decay rate the projection enforces.
    pub decay_rate: f64,
    /// eps > 0, the quadratic term of V_L (per normalised length squared).
    pub epsilon: f64,
    /// d > 0, the width of the smoothed ReLU (units of g).
    pub smoothing: f64,
    /// The nominal network, N inputs and N outputs (normalised lengths per second).
    pub nominal: MlpParameters,
    /// The input-convex network g, N inputs.
    pub lyapunov: IcnnParameters,
}

/// The learned Lyapunov function V_L(x) = sigma_d(g(x~) - g(0)) + eps ||x~||^2 of a
/// [`StableNode`] (Manek and Kolter's construction, paper Sec. "Neural ODE").
#[derive(Clone, Debug)]
pub struct NodeLyapunov<const N: usize> {
    icnn: Icnn,
    offset: f64,
    attractor: SVector<f64, N>,
    scale: f64,
    epsilon: f64,
    smoothing: f64,
}

impl<const N: usize> NodeLyapunov<N> {
    /// V_L and grad V_L with respect to the normalised state x~.
    #[inline]
    fn normalised<T: Real>(&self, xt: &[T; N]) -> (T, [T; N]) {
        let mut grad = [T::constant(0.0); N];
        let g = self.icnn.value_and_gradient_generic(xt, &mut grad) + (-self.offset);
        let (s, ds, dds) = smooth_relu(g.value(), self.smoothing);
        let slope = g.chain(ds, dds);
        let mut v = g.chain(s, ds);
        for k in 0..N {
            v = v + xt[k] * xt[k] * self.epsilon;
            grad[k] = grad[k] * slope + xt[k] * (2.0 * self.epsilon);
        }
        (v, grad)
    }

    /// (x - x*) / s; a non-finite state becomes NaN throughout, so that every network pass
    /// answers NaN there (tanh and softplus would otherwise saturate an infinity into a finite,
    /// wrong number).
    fn normalise(&self, x: &SVector<f64, N>) -> [f64; N] {
        if !crate::all_finite(x) {
            return [f64::NAN; N];
        }
        let mut xt = [0.0; N];
        for k in 0..N {
            xt[k] = (x[k] - self.attractor[k]) / self.scale;
        }
        xt
    }

    /// The input-convex network g.
    pub fn icnn(&self) -> &Icnn {
        &self.icnn
    }
}

impl<const N: usize> LyapunovFunction<N> for NodeLyapunov<N> {
    fn value_and_gradient(&self, x: &SVector<f64, N>) -> (f64, SVector<f64, N>) {
        let (v, g) = self.normalised(&self.normalise(x));
        (v, SVector::from(g) / self.scale)
    }

    /// A certified lower bound (docs/math.md, "Terminal level of a learned V_L"). V_L is convex
    /// (an ICNN with U_k >= 0 and softplus, through the convex non-decreasing smoothed ReLU, plus
    /// eps ||x~||^2), so at every sample p of the circle the tangent plane lies below it: for y
    /// within the chord c = 2 r sin(pi / (2n)) of p, V_L(y) is at least
    /// V_L(p) - ||grad V_L(p)|| c. The n = 720 equally spaced samples leave no point of the
    /// circle farther than c from one of them, so the smallest of these tangent bounds is a lower
    /// bound of min V_L on the circle. Never below the quadratic bound eps r^2 / s^2, which is
    /// the answer in other dimensions. Lowered by a relative 1e-9 for the rounding of V_L; NaN
    /// (a network that overflows) gives the quadratic bound.
    fn sphere_minimum(&self, radius: f64) -> f64 {
        let quadratic = self.epsilon * (radius / self.scale).powi(2);
        if N != 2 {
            return quadratic;
        }
        let n = 720;
        let chord = 2.0 * radius * (std::f64::consts::PI / (2 * n) as f64).sin();
        let mut bound = f64::INFINITY;
        let mut finite = true;
        for i in 0..n {
            let theta = std::f64::consts::TAU * i as f64 / n as f64;
            let mut x = self.attractor;
            x[0] += radius * theta.cos();
            x[1] += radius * theta.sin();
            let (v, g) = self.value_and_gradient(&x);
            let tangent_bound = v - g.norm() * chord;
            finite &= tangent_bound.is_finite();
            bound = bound.min(tangent_bound);
        }
        if finite {
            (bound * (1.0 - 1e-9)).max(quadratic * (1.0 - 1e-9))
        } else {
            quadratic * (1.0 - 1e-9)
        }
    }
}

/// A stable Neural ODE x_dot = f(x) (paper, Sec. "Neural ODE"; Manek and Kolter 2019): a nominal
/// network projected so that its ICNN Lyapunov function decreases at rate alpha_L everywhere. Its
/// certificate is the learned V_L ([`StabilityCertificate::learned`], c1 = eps / s^2).
///
/// `velocity` costs one pass of each network; `jacobian` one [`super::Dual`] pass (the
/// projection contains grad V_L, so the Jacobian needs Hessian-vector products of g). Neither
/// allocates.
#[derive(Clone, Debug)]
pub struct StableNode<const N: usize> {
    parameters: StableNodeParameters,
    nominal: Mlp,
    nominal_at_attractor: [f64; N],
    features_at_attractor: [f64; MAX_WIDTH],
    lyapunov: Arc<NodeLyapunov<N>>,
    certificate: StabilityCertificate<N>,
    attractor: SVector<f64, N>,
}

impl<const N: usize> StableNode<N> {
    /// Validates the weights (shapes, finiteness, U_k >= 0 of the ICNN) and the constants.
    pub fn new(parameters: StableNodeParameters) -> Result<Self, Error> {
        if parameters.attractor.len() != N {
            return Err(Error::NetworkShape {
                what: "Neural ODE attractor",
                detail: format!("{} entries for a {N}-D state", parameters.attractor.len()),
            });
        }
        let attractor = SVector::<f64, N>::from_column_slice(&parameters.attractor);
        crate::check_finite_matrix("attractor", &attractor)?;
        crate::check_positive(&[
            ("Neural ODE scale", parameters.scale),
            ("decay rate alpha_L", parameters.decay_rate),
            ("V_L epsilon", parameters.epsilon),
            ("smoothed ReLU width", parameters.smoothing),
        ])?;
        let nominal = Mlp::new(parameters.nominal.clone())?;
        let icnn = Icnn::new(parameters.lyapunov.clone())?;
        if nominal.inputs() != N || nominal.outputs() != N || icnn.inputs() != N {
            return Err(Error::NetworkShape {
                what: "Neural ODE networks",
                detail: format!(
                    "nominal {} -> {}, ICNN {} inputs, for a {N}-D state",
                    nominal.inputs(),
                    nominal.outputs(),
                    icnn.inputs()
                ),
            });
        }
        let zero = [0.0; N];
        let mut nominal_at_attractor = [0.0; N];
        let mut features_at_attractor = [0.0; MAX_WIDTH];
        nominal.forward_with_features(&zero, &mut nominal_at_attractor, &mut features_at_attractor);
        let mut scratch = [0.0; N];
        let offset = icnn.value_and_gradient_generic(&zero, &mut scratch);
        let lyapunov = Arc::new(NodeLyapunov {
            icnn,
            offset,
            attractor,
            scale: parameters.scale,
            epsilon: parameters.epsilon,
            smoothing: parameters.smoothing,
        });
        let certificate = StabilityCertificate::learned(
            attractor,
            lyapunov.clone(),
            parameters.decay_rate,
            parameters.epsilon / (parameters.scale * parameters.scale),
        )?;
        Ok(Self {
            parameters,
            nominal,
            nominal_at_attractor,
            features_at_attractor,
            lyapunov,
            certificate,
            attractor,
        })
    }

    /// The weights and constants.
    pub fn parameters(&self) -> &StableNodeParameters {
        &self.parameters
    }

    /// The learned Lyapunov function V_L.
    pub fn lyapunov(&self) -> &NodeLyapunov<N> {
        &self.lyapunov
    }

    fn normalise(&self, x: &SVector<f64, N>) -> [f64; N] {
        self.lyapunov.normalise(x)
    }

    /// f^ at a normalised state, and the last hidden activations minus theirs at the attractor
    /// (so that f^ = W_K features: the DS is linear in its last-layer weights W_K; the bias
    /// cancels in net(x~) - net(0)).
    #[inline]
    fn nominal_normalised<T: Real>(&self, xt: &[T; N]) -> ([T; N], [T; MAX_WIDTH]) {
        let mut out = [T::constant(0.0); N];
        let mut features = [T::constant(0.0); MAX_WIDTH];
        self.nominal
            .forward_with_features(xt, &mut out, &mut features);
        for k in 0..N {
            out[k] = out[k] + (-self.nominal_at_attractor[k]);
        }
        for (f, f0) in features.iter_mut().zip(&self.features_at_attractor) {
            *f = *f + (-f0);
        }
        (out, features)
    }

    /// The projected velocity f~ at a normalised state.
    #[inline]
    fn velocity_normalised<T: Real>(&self, xt: &[T; N]) -> [T; N] {
        let (f, _) = self.nominal_normalised(xt);
        let (v, g) = self.lyapunov.normalised(xt);
        self.project(f, v, &g)
    }

    /// f^(x), the nominal network's velocity before the stabilising projection (state units per
    /// second): the unconstrained DS of Eq. node-clf.
    pub fn nominal_velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        SVector::from(self.nominal_normalised(&self.normalise(x)).0) * self.parameters.scale
    }

    /// Everything the last-layer projection (paper, Eqs. node-clf, node-cbf) needs at x, from one
    /// pass of each network: f^(x), the stable velocity f(x), V_L and grad V_L, and the features
    /// phi(x) of the last layer, written to `features[..width]`, with f^(x) = s W_K phi(x) (the
    /// DS is linear in its last-layer weights W_K; the bias cancels in net(x~) - net(0)).
    pub fn last_layer_terms(
        &self,
        x: &SVector<f64, N>,
        features: &mut [f64; MAX_WIDTH],
    ) -> LastLayerTerms<'_, N> {
        let xt = self.normalise(x);
        let (fhat, phi) = self.nominal_normalised(&xt);
        *features = phi;
        let (v, g) = self.lyapunov.normalised(&xt);
        let f = self.project(fhat, v, &g);
        let s = self.parameters.scale;
        let layers = &self.parameters.nominal.layers;
        LastLayerTerms {
            nominal: SVector::from(fhat) * s,
            velocity: SVector::from(f) * s,
            lyapunov: v,
            lyapunov_gradient: SVector::from(g) / s,
            layer: &layers[layers.len() - 1],
        }
    }

    /// f~ = f^ - grad V_L ReLU(grad V_L . f^ + alpha_L V_L) / ||grad V_L||^2 (normalised frame).
    #[inline]
    fn project<T: Real>(&self, mut f: [T; N], v: T, g: &[T; N]) -> [T; N] {
        let mut q = v * self.parameters.decay_rate;
        let mut g2 = T::constant(0.0);
        for k in 0..N {
            q = q + g[k] * f[k];
            g2 = g2 + g[k] * g[k];
        }
        if q.value() > 0.0 && g2.value() > f64::MIN_POSITIVE {
            let ratio = q / g2;
            for k in 0..N {
                f[k] = f[k] - g[k] * ratio;
            }
        }
        f
    }
}

/// What [`StableNode::last_layer_terms`] returns (state units; V_L dimensionless).
#[derive(Clone, Copy, Debug)]
pub struct LastLayerTerms<'a, const N: usize> {
    /// f^(x), the unprojected nominal network (state units per second).
    pub nominal: SVector<f64, N>,
    /// f(x), the stable NODE's velocity.
    pub velocity: SVector<f64, N>,
    /// V_L(x).
    pub lyapunov: f64,
    /// grad V_L(x).
    pub lyapunov_gradient: SVector<f64, N>,
    /// The last layer (W_K: N rows, `inputs` = the feature width).
    pub layer: &'a Dense,
}

impl<const N: usize> DynamicalSystem<N> for StableNode<N> {
    fn velocity(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        SVector::from(self.velocity_normalised(&self.normalise(x))) * self.parameters.scale
    }

    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.velocity_and_jacobian(x).1
    }

    fn velocity_and_jacobian(&self, x: &SVector<f64, N>) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        let xt = self.normalise(x);
        let s = self.parameters.scale;
        let dual = super::Dual::<N>::variables(&xt);
        let f = self.velocity_normalised(&dual);
        // d f / dx = s (d f~ / d x~) (1 / s).
        let velocity = SVector::from_fn(|i, _| f[i].value * s);
        let jacobian = SMatrix::from_fn(|i, k| f[i].tangent[k]);
        (velocity, jacobian)
    }

    fn attractor(&self) -> &SVector<f64, N> {
        &self.attractor
    }

    fn certificate(&self) -> &StabilityCertificate<N> {
        &self.certificate
    }
}
