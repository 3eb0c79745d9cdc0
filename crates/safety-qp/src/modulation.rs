//! The reference-direction modulation baseline (Huber et al.; paper, Sec. "Modulation").

use crate::filters::{check_state, nominal_velocity, FilterOutcome, FilterStatus, SafetyFilter};
use crate::Error;
use ds_models::{all_finite, DynamicalSystem};
use geometry::{ModulationGeometry, SafetyFunction};
use nalgebra::{SMatrix, SVector};

/// What modulation does while the flow moves away from an obstacle (f . n >= 0 or > 0 with n
/// the obstacle's outward normal at x; docs/math.md, "Modulation").
///
/// [`TailEffect::Present`] and [`TailEffect::Removed`] follow the reference library's
/// `tail_effect` flag (`True` and `False`, checked against its points in `fixtures/peers`);
/// [`TailEffect::Unmodulated`] is the paper's sentence (Sec. "Minimum intervention versus local
/// safeguards": modulation "deflects whenever the flow points toward the obstacle").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TailEffect {
    /// The full M = E D E^-1 everywhere, also behind the obstacle: the flow is compressed
    /// radially and stretched tangentially while moving away (`tail_effect=True`). The
    /// correction is nonzero at every state outside the reference point.
    Present,
    /// Where f . n > 0 the radial eigenvalue is 1 (no radial compression while moving away) but
    /// the tangential stretch 1 + w/Gamma stays (`tail_effect=False`, the library's
    /// "tail-effect rule"): the correction is still nonzero wherever f has a tangential
    /// component.
    Removed,
    /// Where f . n >= 0 the obstacle's factor is M = I: no modulation at all while the flow
    /// points away from the obstacle, the full M where it points towards it (f . n < 0). With
    /// one obstacle the correction is exactly zero while moving away. The variant of Table I.
    Unmodulated,
}

/// Settings of [`ModulationFilter`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub struct ModulationSettings {
    /// Each obstacle's factor while the flow moves away from it (see [`TailEffect`]).
    pub tail_effect: TailEffect,
}

impl Default for ModulationSettings {
    /// The paper's modulation: [`TailEffect::Unmodulated`].
    fn default() -> Self {
        Self {
            tail_effect: TailEffect::Unmodulated,
        }
    }
}

impl ModulationSettings {
    /// These settings with [`ModulationSettings::tail_effect`] set to `tail_effect`.
    pub fn with_tail_effect(mut self, tail_effect: TailEffect) -> Self {
        self.tail_effect = tail_effect;
        self
    }
}

/// x_dot = M(x) f(x) with M = E D E^-1 per obstacle (paper, Sec. "Modulation"), in the convention
/// of the public reference library (docs/math.md, "Modulation"; checked against its 80 points):
/// E = [r, e_1, ..., e_{N-1}] with r the reference direction (towards the reference point) and e
/// an orthonormal basis of the tangent space of the normal n (in 2-D, e = n rotated +90 degrees);
/// D = diag(1 - w/Gamma, 1 + w/Gamma, ...) with Gamma clamped at 1 inside the obstacle (so the
/// radial eigenvalue is 0 there and there is no push-out). While the flow moves away from an
/// obstacle its factor is changed as [`ModulationSettings::tail_effect`] says.
///
/// Several obstacles are combined as Khansari-Zadeh and Billard (2012) do: M = M_1 M_2 ... M_K with
/// weights w_k = prod_{i != k} (Gamma_i - 1) / ((Gamma_k - 1) + (Gamma_i - 1)) (w = 1 for one
/// obstacle; 0/0 counts as 1/2).
pub struct ModulationFilter<D, O> {
    ds: D,
    obstacles: Vec<O>,
    settings: ModulationSettings,
}

impl<D, O> ModulationFilter<D, O> {
    /// The filter around at least one obstacle.
    pub fn new(ds: D, obstacles: Vec<O>, settings: ModulationSettings) -> Result<Self, Error> {
        if obstacles.is_empty() {
            return Err(Error::NoObstacle);
        }
        Ok(Self {
            ds,
            obstacles,
            settings,
        })
    }
}

/// An orthonormal basis of the tangent space of the unit normal n, as the columns 1..N of E, in
/// any dimension: in 2-D n rotated +90 degrees, otherwise Gram-Schmidt on the coordinate axes
/// (the N - 1 axes least aligned with n always suffice).
fn tangent_basis<const N: usize>(n: &SVector<f64, N>, e: &mut SMatrix<f64, N, N>) {
    if N == 2 {
        e[(0, 1)] = -n[1];
        e[(1, 1)] = n[0];
        return;
    }
    let mut found = 0;
    for axis in 0..N {
        if found + 1 == N {
            break;
        }
        let mut v = SVector::<f64, N>::zeros();
        v[axis] = 1.0;
        v -= n * n.dot(&v);
        for j in 1..=found {
            let b = e.column(j).into_owned();
            v -= b * b.dot(&v);
        }
        let norm = v.norm();
        if norm > 1e-8 {
            e.set_column(found + 1, &(v / norm));
            found += 1;
        }
    }
}

impl<D, O> ModulationFilter<D, O> {
    /// The obstacles.
    pub fn obstacles(&self) -> &[O] {
        &self.obstacles
    }
}

/// M(x) f: the velocity `f` at x modulated around `obstacles` (see [`ModulationFilter`]), with
/// `tail_effect` deciding each obstacle's factor while the flow moves away from it; NaN if a
/// Gamma is NaN.
pub fn modulate<const N: usize, O: ModulationGeometry<N>>(
    obstacles: &[O],
    tail_effect: TailEffect,
    x: &SVector<f64, N>,
    f: &SVector<f64, N>,
) -> SVector<f64, N> {
    // Gamma clamped at 1 inside; NaN stays NaN (f64::max would drop it and modulate as if on
    // the boundary).
    let clamped = |g: f64| if g.is_nan() { g } else { g.max(1.0) };
    let mut v = *f;
    for (k, obstacle) in obstacles.iter().enumerate() {
        let gamma_k = clamped(obstacle.gamma(x));
        if gamma_k.is_nan() {
            return SVector::from_element(f64::NAN);
        }
        let mut weight = 1.0;
        for (i, other) in obstacles.iter().enumerate() {
            if i != k {
                let (a, b) = (gamma_k - 1.0, clamped(other.gamma(x)) - 1.0);
                if b.is_nan() {
                    return SVector::from_element(f64::NAN);
                }
                weight *= if a + b > 0.0 { b / (a + b) } else { 0.5 };
            }
        }
        let n = obstacle.normal(x);
        let r = obstacle.reference_direction(x);
        if n.norm() == 0.0 || r.norm() == 0.0 {
            continue; // at the reference point: no direction to modulate along
        }
        // f . n with f the velocity modulated by the obstacles before this one (f itself for one
        // obstacle): positive or zero while moving away.
        let outward = v.dot(&n);
        let radial = match tail_effect {
            TailEffect::Present => 1.0 - weight / gamma_k,
            TailEffect::Removed if outward > 0.0 => 1.0,
            TailEffect::Removed => 1.0 - weight / gamma_k,
            // M_k = I: v passes this obstacle unchanged.
            TailEffect::Unmodulated if outward >= 0.0 => continue,
            TailEffect::Unmodulated => 1.0 - weight / gamma_k,
        };
        let mut e = SMatrix::<f64, N, N>::zeros();
        e.set_column(0, &r);
        tangent_basis(&n, &mut e);
        let Some(e_inv) = e.try_inverse() else {
            continue;
        };
        let tangential = 1.0 + weight / gamma_k;
        let mut coefficients = e_inv * v;
        coefficients[0] *= radial;
        for j in 1..N {
            coefficients[j] *= tangential;
        }
        v = e * coefficients;
    }
    v
}

impl<const N: usize, D, O> SafetyFilter<N> for ModulationFilter<D, O>
where
    D: DynamicalSystem<N>,
    O: ModulationGeometry<N> + SafetyFunction<N>,
{
    fn filter(&self, x: &SVector<f64, N>) -> Result<FilterOutcome<N>, Error> {
        check_state(x)?;
        let f = nominal_velocity(&self.ds, x)?;
        let command = modulate(&self.obstacles, self.settings.tail_effect, x, &f);
        let correction = command - f;
        if !all_finite(&command) {
            return Err(Error::NotFinite {
                what: "modulated command (Gamma, normal or reference direction)",
            });
        }
        // NaN-propagating minimum: an obstacle whose h cannot be computed is not dropped.
        let safety = self
            .obstacles
            .iter()
            .map(|o| o.value(x))
            .fold(f64::INFINITY, |m, h| {
                if m.is_nan() || h.is_nan() {
                    f64::NAN
                } else {
                    m.min(h)
                }
            });
        if !safety.is_finite() {
            return Err(Error::NotFinite { what: "h(x)" });
        }
        Ok(FilterOutcome {
            command,
            nominal: f,
            correction,
            slack: 0.0,
            status: if correction.iter().all(|c| *c == 0.0) {
                FilterStatus::Passthrough
            } else {
                FilterStatus::Corrected
            },
            value: None,
            safety,
        })
    }
}
