//! The regression targets of the value network V_theta and its accuracy against the exact V
//! (paper, Sec. "Neural ODE": "an MLP V_theta regressed on rollout targets
//! {x0, min_tau h(phi_tau(x0))}", Eq. truncated-value).
//!
//! Plain data in: the caller evaluates the exact value (e.g. `reach_value::RolloutValue` over a
//! grid) and passes the numbers; nothing here integrates or samples.

use crate::Error;
use nalgebra::SVector;

/// The first non-finite element of `values`, as [`Error::NonFiniteData`].
fn check_finite(what: &'static str, values: &[f64]) -> Result<(), Error> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFiniteData { what, index }),
        None => Ok(()),
    }
}

/// The clip level must be > 0 (+inf: no clipping), never NaN.
fn check_ceiling(ceiling: f64) -> Result<(), Error> {
    if ceiling > 0.0 {
        Ok(())
    } else {
        Err(Error::OutOfRange {
            what: "value-target ceiling",
            value: ceiling,
            expected: "> 0 (+inf for no clipping)",
        })
    }
}

/// The training data of V_theta: states and the exact value V(x) at each, clipped from above at
/// `ceiling`, min(V(x), ceiling). Above any positive level the filter's constraint
/// grad V . (f + u) + alpha_V V >= 0 holds with grad V = 0, so the filter is inactive either way;
/// the clip spends the network's capacity on the {V = 0} boundary. Feed to
/// [`fit_value_network`](crate::fit_value_network).
#[derive(Clone, Debug, PartialEq)]
pub struct ValueTargets<const N: usize> {
    /// The training states.
    pub states: Vec<SVector<f64, N>>,
    /// min(V(x), ceiling) at each state (state length unit, as h).
    pub targets: Vec<f64>,
    /// The clip level (state length unit; +inf: none).
    pub ceiling: f64,
}

impl<const N: usize> ValueTargets<N> {
    /// The targets from the exact values `exact` at `states` (one per state, finite, e.g. a
    /// rollout V), clipped at `ceiling` (> 0, +inf for none). A length mismatch, a non-finite
    /// state or value, or a bad ceiling is a typed error.
    pub fn clipped(
        states: Vec<SVector<f64, N>>,
        exact: &[f64],
        ceiling: f64,
    ) -> Result<Self, Error> {
        if states.len() != exact.len() {
            return Err(Error::SizeMismatch {
                what: "exact values (one per state)",
                expected: states.len(),
                found: exact.len(),
            });
        }
        check_ceiling(ceiling)?;
        if let Some(index) = states.iter().position(|x| x.iter().any(|c| !c.is_finite())) {
            return Err(Error::NonFiniteData {
                what: "value-target state",
                index,
            });
        }
        check_finite("exact value", exact)?;
        Ok(Self {
            states,
            targets: exact.iter().map(|v| v.min(ceiling)).collect(),
            ceiling,
        })
    }
}

/// A learned value V_theta against the exact V on held-out states: regression errors against the
/// clipped exact V (the target of [`ValueTargets`]), signs against the exact V itself. A
/// false-safe state (V_theta >= 0 where V < 0) is one the learned filter would let through
/// unchanged although the nominal rollout enters the obstacle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueAccuracy {
    /// Number of states compared.
    pub states: usize,
    /// max |V_theta - min(V, ceiling)| (state length unit).
    pub max_abs_error: f64,
    /// mean |V_theta - min(V, ceiling)| (state length unit).
    pub mean_abs_error: f64,
    /// Fraction of states where sign(V_theta) = sign(V) ({>= 0} against {< 0}), in [0, 1].
    pub sign_agreement: f64,
    /// States with V < 0.
    pub unsafe_states: usize,
    /// States with V_theta >= 0 and V < 0.
    pub false_safe: usize,
    /// States with V_theta < 0 and V >= 0.
    pub false_unsafe: usize,
}

impl ValueAccuracy {
    /// Compares `learned` (V_theta) with `exact` (V) state by state (equal lengths, at least one
    /// state, all finite); errors are taken against min(V, `ceiling`) (`ceiling` > 0, +inf for
    /// none).
    pub fn of(learned: &[f64], exact: &[f64], ceiling: f64) -> Result<Self, Error> {
        if learned.len() != exact.len() {
            return Err(Error::SizeMismatch {
                what: "learned values (one per exact value)",
                expected: exact.len(),
                found: learned.len(),
            });
        }
        if exact.is_empty() {
            return Err(Error::TooFewSamples {
                what: "the value accuracy",
                needed: 1,
                found: 0,
            });
        }
        check_ceiling(ceiling)?;
        check_finite("learned value", learned)?;
        check_finite("exact value", exact)?;
        let n = exact.len() as f64;
        let pairs = || learned.iter().zip(exact);
        let errors = pairs().map(|(a, b)| (a - b.min(ceiling)).abs());
        let max_abs_error = errors.clone().fold(0.0f64, f64::max);
        let mean_abs_error = errors.sum::<f64>() / n;
        let agree = pairs()
            .filter(|(a, b)| (**a >= 0.0) == (**b >= 0.0))
            .count();
        Ok(Self {
            states: exact.len(),
            max_abs_error,
            mean_abs_error,
            sign_agreement: agree as f64 / n,
            unsafe_states: exact.iter().filter(|v| **v < 0.0).count(),
            false_safe: pairs().filter(|(a, b)| **a >= 0.0 && **b < 0.0).count(),
            false_unsafe: pairs().filter(|(a, b)| **a < 0.0 && **b >= 0.0).count(),
        })
    }

    /// False-safe states over all states, in [0, 1].
    pub fn false_safe_rate(&self) -> f64 {
        self.false_safe as f64 / self.states as f64
    }

    /// False-safe states over the unsafe ones (V < 0), in [0, 1]; 0 when none is unsafe.
    pub fn false_safe_rate_among_unsafe(&self) -> f64 {
        self.false_safe as f64 / self.unsafe_states.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn targets_are_the_exact_values_clipped_at_the_ceiling() {
        let states = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(0.0, 1.0),
        ];
        let t = ValueTargets::clipped(states.clone(), &[-0.5, 0.2, 3.0], 1.0).unwrap();
        assert_eq!(t.targets, vec![-0.5, 0.2, 1.0]);
        assert_eq!(t.states, states);
        let none = ValueTargets::clipped(states.clone(), &[-0.5, 0.2, 3.0], f64::INFINITY).unwrap();
        assert_eq!(none.targets, vec![-0.5, 0.2, 3.0]);
        assert!(matches!(
            ValueTargets::clipped(states.clone(), &[0.0, 1.0], 1.0),
            Err(Error::SizeMismatch {
                expected: 3,
                found: 2,
                ..
            })
        ));
        // min(NaN, c) would read as c: a NaN exact value is refused, never clipped to safe.
        assert!(matches!(
            ValueTargets::clipped(states.clone(), &[0.0, f64::NAN, 1.0], 1.0),
            Err(Error::NonFiniteData { index: 1, .. })
        ));
        for bad in [0.0, -1.0, f64::NAN] {
            assert!(matches!(
                ValueTargets::clipped(states.clone(), &[0.0, 0.0, 0.0], bad),
                Err(Error::OutOfRange { .. })
            ));
        }
    }

    /// The counts on a hand-made example: one false-safe, one false-unsafe, errors against the
    /// clipped values.
    #[test]
    fn accuracy_counts_false_safe_and_false_unsafe_states() {
        let exact = [-0.2, -0.1, 0.3, 5.0];
        let learned = [-0.25, 0.05, -0.01, 1.0];
        let a = ValueAccuracy::of(&learned, &exact, 1.0).unwrap();
        assert_eq!(a.states, 4);
        assert_eq!(a.unsafe_states, 2);
        assert_eq!(a.false_safe, 1);
        assert_eq!(a.false_unsafe, 1);
        assert_eq!(a.sign_agreement, 0.5);
        // Errors 0.05, 0.15, 0.31, 0 (5.0 clipped to 1.0).
        assert!((a.max_abs_error - 0.31).abs() < 1e-15);
        assert!((a.mean_abs_error - 0.51 / 4.0).abs() < 1e-15);
        assert_eq!(a.false_safe_rate(), 0.25);
        assert_eq!(a.false_safe_rate_among_unsafe(), 0.5);
        // A perfect learner: no error, full agreement.
        let p = ValueAccuracy::of(&[-0.2, -0.1, 0.3, 1.0], &exact, 1.0).unwrap();
        assert_eq!(
            (p.max_abs_error, p.sign_agreement, p.false_safe),
            (0.0, 1.0, 0)
        );
        assert!(matches!(
            ValueAccuracy::of(&[], &[], 1.0),
            Err(Error::TooFewSamples { .. })
        ));
        assert!(matches!(
            ValueAccuracy::of(&[0.0], &[f64::INFINITY], 1.0),
            Err(Error::NonFiniteData { .. })
        ));
        assert!(matches!(
            ValueAccuracy::of(&[0.0, 1.0], &[0.0], 1.0),
            Err(Error::SizeMismatch { .. })
        ));
    }
}
