//! The paper's last-layer projection for the Neural ODE (Sec. "Neural ODE", Eqs. node-clf and
//! node-cbf): a QP over the last-layer weights of the nominal network, not over an additive
//! correction of the velocity.

use crate::filters::{
    check_gain, check_state, Fallback, FilterOutcome, FilterStatus, InfeasiblePolicy,
};
use crate::{Error, SafetyFilter};
use ds_models::neural::MAX_WIDTH;
use ds_models::{all_finite, DynamicalSystem, StableNode};
use geometry::SafetyFunction;
use nalgebra::SVector;
use reach_value::ValueFunction;

/// Settings of [`LastLayerFilter`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LastLayerSettings {
    /// alpha_V > 0 (1/s) of Eq. node-cbf.
    pub value_gain: f64,
    /// What to do when Eqs. node-clf and node-cbf cannot both hold: `Priority` keeps node-cbf
    /// (safety before the decay rate), `Stop` commands zero velocity.
    pub infeasible: InfeasiblePolicy,
}

impl Default for LastLayerSettings {
    /// The paper's LASA panel (b): alpha_V = 1 1/s, node-cbf kept when infeasible.
    fn default() -> Self {
        Self {
            value_gain: 1.0,
            infeasible: InfeasiblePolicy::Priority,
        }
    }
}

impl LastLayerSettings {
    /// These settings with [`LastLayerSettings::value_gain`] set to `value_gain`.
    pub fn with_value_gain(mut self, value_gain: f64) -> Self {
        self.value_gain = value_gain;
        self
    }
    /// These settings with [`LastLayerSettings::infeasible`] set to `infeasible`.
    pub fn with_infeasible(mut self, infeasible: InfeasiblePolicy) -> Self {
        self.infeasible = infeasible;
        self
    }
}

/// Eqs. node-clf / node-cbf: min ||theta - theta_dagger||^2 over the last-layer weights theta = W_K
/// of the Neural ODE's nominal network, s.t. grad V_L . x_dot(theta) + alpha_L V_L <= 0 and
/// grad V . x_dot(theta) + alpha_V V >= 0, with x_dot(theta) = s theta phi(x) linear in theta
/// (theta_dagger: the trained weights, phi: the last hidden features).
///
/// The QP is solved exactly in weight space (the two rows' Gram matrix, every active set). Without
/// the CBF row it reproduces the stable NODE's own velocity (Manek and Kolter's projection is
/// the same minimum-norm step), and because the weight-space norm of a velocity change
/// s dtheta phi is ||dtheta|| >= ||dx_dot|| / (s ||phi||) with equality for rank-one dtheta, the
/// command equals a velocity-space minimum-norm filter with a hard CLF row and the CBF row (both
/// asserted in the tests). `nominal` in the outcome is the stable NODE's velocity f(x), so that
/// intervention metrics compare with the additive filters.
///
/// Like [`crate::CbfOnV`], whose only barrier is V, it only drives V up towards 0 from a state
/// with V < 0 and can collide from there (docs/math.md, "Which filter is safe from V < 0"); it keeps the certified decay
/// exactly where the stacked filter (which adds CBF-on-h) does not. `docs/paper/node_filters.md`
/// compares them on JShape.
pub struct LastLayerFilter<'a, const N: usize, V, S> {
    node: &'a StableNode<N>,
    value: V,
    safety: S,
    settings: LastLayerSettings,
}

impl<'a, const N: usize, V, S> LastLayerFilter<'a, N, V, S> {
    /// The filter; the gain must be positive. alpha_L is the NODE's certified decay rate.
    pub fn new(
        node: &'a StableNode<N>,
        value: V,
        safety: S,
        settings: LastLayerSettings,
    ) -> Result<Self, Error> {
        check_gain("value gain alpha_V", settings.value_gain)?;
        Ok(Self {
            node,
            value,
            safety,
            settings,
        })
    }
}

/// A row n . dtheta >= b in weight space (N x width), n = c (a outer phi).
struct Row<const N: usize> {
    direction: SVector<f64, N>,
    coefficient: f64,
    bound: f64,
}

/// <a outer phi, b outer phi> over the first `width` features.
fn weight_dot<const N: usize>(a: &Row<N>, b: &Row<N>, phi: &[f64]) -> f64 {
    let mut sum = 0.0;
    for i in 0..N {
        let mut row = 0.0;
        for p in phi {
            // (c_a a_i p) (c_b b_i p), accumulated entry by entry as a weight-space dot product.
            row += (a.coefficient * a.direction[i] * p) * (b.coefficient * b.direction[i] * p);
        }
        sum += row;
    }
    sum
}

/// The exact minimiser of ||dtheta||^2 / 2 over at most two rows, as multipliers; `None` when
/// infeasible.
fn solve_rows<const N: usize>(rows: &[Row<N>], phi: &[f64]) -> Option<[f64; 2]> {
    let m = rows.len().min(2);
    let gram = [
        [
            weight_dot(&rows[0], &rows[0], phi),
            if m > 1 {
                weight_dot(&rows[0], &rows[1], phi)
            } else {
                0.0
            },
        ],
        [
            0.0,
            if m > 1 {
                weight_dot(&rows[1], &rows[1], phi)
            } else {
                0.0
            },
        ],
    ];
    let g01 = gram[0][1];
    let satisfied = |lambda: [f64; 2]| {
        rows.iter().take(m).enumerate().all(|(i, r)| {
            let (mut lhs, mut size) = (0.0, 1.0 + r.bound.abs());
            for (j, l) in lambda.iter().enumerate().take(m) {
                let gij = match (i, j) {
                    (0, 0) => gram[0][0],
                    (1, 1) => gram[1][1],
                    _ => g01,
                };
                lhs += l * gij;
                size += (l * gij).abs();
            }
            // Relative to the size of the terms, so that ill-conditioned but feasible corners
            // (nearly opposite rows) are accepted, as in `solve_small`.
            lhs >= r.bound - 1e-10 * size
        })
    };
    let mut candidates: [Option<[f64; 2]>; 4] = [Some([0.0, 0.0]), None, None, None];
    for (i, slot) in (0..m).zip(1..) {
        let g = gram[i][i];
        if g > f64::MIN_POSITIVE {
            let mut l = [0.0; 2];
            l[i] = rows[i].bound / g;
            candidates[slot] = Some(l);
        }
    }
    if m == 2 {
        let det = gram[0][0] * gram[1][1] - g01 * g01;
        if det.abs() > 1e-14 * gram[0][0] * gram[1][1] {
            let (b0, b1) = (rows[0].bound, rows[1].bound);
            candidates[3] = Some([
                (gram[1][1] * b0 - g01 * b1) / det,
                (gram[0][0] * b1 - g01 * b0) / det,
            ]);
        }
    }
    let norm =
        |l: [f64; 2]| l[0] * l[0] * gram[0][0] + 2.0 * l[0] * l[1] * g01 + l[1] * l[1] * gram[1][1];
    candidates
        .into_iter()
        .flatten()
        .filter(|l| l.iter().all(|v| *v >= 0.0) && satisfied(*l))
        .min_by(|a, b| norm(*a).total_cmp(&norm(*b)))
}

impl<const N: usize, V, S> SafetyFilter<N> for LastLayerFilter<'_, N, V, S>
where
    V: ValueFunction<N>,
    S: SafetyFunction<N>,
{
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        check_state(x)?;
        let node = self.node;
        let mut features = [0.0; MAX_WIDTH];
        let terms = node.last_layer_terms(x, &mut features);
        let phi = &features[..terms.layer.inputs];
        let s = node.parameters().scale;
        let unconstrained = terms.nominal;
        let f = terms.velocity;
        let (vl, grad_vl) = (terms.lyapunov, terms.lyapunov_gradient);
        let alpha_l = node.certificate().decay_rate();
        let finite_terms = all_finite(&unconstrained)
            && all_finite(&f)
            && vl.is_finite()
            && all_finite(&grad_vl)
            && phi.iter().all(|p| p.is_finite());
        if !finite_terms {
            return Err(Error::NotFinite {
                what: "the Neural ODE's velocity, V_L or last-layer features at x",
            });
        }
        let v = self.value.evaluate(x)?;
        if !(v.value.is_finite() && all_finite(&v.gradient)) {
            return Err(Error::NotFinite {
                what: "V(x) or grad V(x)",
            });
        }
        // Rows on dtheta: x_dot = f^ + s dtheta phi.
        let rows = [
            // node-cbf: grad V . (f^ + s dtheta phi) + alpha_V V >= 0.
            Row {
                direction: v.gradient,
                coefficient: s,
                bound: -(v.gradient.dot(&unconstrained) + self.settings.value_gain * v.value),
            },
            // node-clf: -grad V_L . s dtheta phi >= grad V_L . f^ + alpha_L V_L.
            Row {
                direction: grad_vl,
                coefficient: -s,
                bound: grad_vl.dot(&unconstrained) + alpha_l * vl,
            },
        ];
        let phi2: f64 = phi.iter().map(|p| p * p).sum();
        // dtheta = sum_i lambda_i c_i (d_i outer phi), so s dtheta phi = s ||phi||^2 sum lambda_i c_i d_i.
        let velocity_of = |lambda: [f64; 2], rows: &[Row<N>]| {
            let mut dx = SVector::<f64, N>::zeros();
            for (l, r) in lambda.iter().zip(rows) {
                dx += r.direction * (l * r.coefficient);
            }
            unconstrained + dx * (s * phi2)
        };
        let (command, status) = match solve_rows(&rows, phi) {
            Some(l) => {
                let status = if l[0] > 0.0 {
                    FilterStatus::Corrected
                } else {
                    FilterStatus::Passthrough
                };
                (velocity_of(l, &rows), status)
            }
            None => match self.settings.infeasible {
                InfeasiblePolicy::Priority => match solve_rows(&rows[..1], phi) {
                    Some(l) => (
                        velocity_of(l, &rows[..1]),
                        FilterStatus::Infeasible {
                            fallback: Fallback::Priority { kept: 1 },
                        },
                    ),
                    None => (
                        unconstrained,
                        FilterStatus::Infeasible {
                            fallback: Fallback::Priority { kept: 0 },
                        },
                    ),
                },
                InfeasiblePolicy::Stop => (
                    SVector::zeros(),
                    FilterStatus::Infeasible {
                        fallback: Fallback::Stop,
                    },
                ),
            },
        };
        let safety = self.safety.value(x);
        if !(all_finite(&command) && safety.is_finite()) {
            return Err(Error::NotFinite {
                what: "last-layer command or h(x)",
            });
        }
        Ok(FilterOutcome {
            command,
            nominal: f,
            correction: command - f,
            slack: 0.0,
            status,
            value: Some(v.value),
            safety,
        })
    }
}
