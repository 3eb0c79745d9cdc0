//! The model file of the public Python `lpvds` package (and its DAMM clustering): JSON with the
//! declared sizes `K` (components) and `M` (state dimension) and the arrays `Prior`, `Mu`,
//! `Sigma`, `A`, `attractor`, optionally `P`.

use crate::Error;
use nalgebra::{SMatrix, SVector};
use serde_json::Value;
use std::path::Path;

/// An LPV-DS as the Python `lpvds` package writes it, in N dimensions (the file's units; the
/// package works in the units of its demonstrations).
#[derive(Clone, Debug, PartialEq)]
pub struct LpvdsModel<const N: usize> {
    /// pi_k (`Prior`, or `Priors` as DAMM names it), K entries.
    pub priors: Vec<f64>,
    /// mu_k (`Mu`, K x M: a row per component).
    pub means: Vec<SVector<f64, N>>,
    /// Sigma_k (`Sigma`, K x M x M).
    pub covariances: Vec<SMatrix<f64, N, N>>,
    /// A_k (`A`, K x M x M).
    pub matrices: Vec<SMatrix<f64, N, N>>,
    /// x* (`attractor`, or `x_att`; M entries).
    pub attractor: SVector<f64, N>,
    /// P (`P`, M x M), when the file has one; without it a caller finds a common Lyapunov
    /// matrix for the A_k (e.g. `ds_learn::common_lyapunov`) or refuses the model.
    pub lyapunov_matrix: Option<SMatrix<f64, N, N>>,
}

/// The format named in errors.
const FORMAT: &str = "lpvds JSON";

/// Reads an `lpvds` model file (at most [`MAX_FILE_BYTES`](crate::MAX_FILE_BYTES)) and parses it
/// with [`parse_lpvds_json`].
pub fn load_lpvds_json<const N: usize>(path: &Path) -> Result<LpvdsModel<N>, Error> {
    let bytes = crate::source::read(path)?;
    let file = path.display().to_string();
    let text = std::str::from_utf8(&bytes).map_err(|e| Error::Corrupt {
        file: file.clone(),
        format: FORMAT,
        reason: format!("not UTF-8 ({e})"),
    })?;
    parse_lpvds_json(text, &file)
}

/// Parses the JSON of an `lpvds` model; `file` names it in errors.
///
/// The layout is read from the declared sizes, never guessed from the arrays: the package writes
/// `"K"`, the number of components, and `"M": Mu.shape[1]` with `Mu` of shape (K, M) `ravel()`ed
/// (and reads it back with `reshape(K, -1)`), so `Mu` is K x M (a row per component), `Sigma`
/// and `A` are K x M x M and `P` is M x M, row-major. Each array may be nested to exactly that
/// shape or flat (the package writes `ravel()`ed arrays) with the product of the sizes as its
/// length; any other shape, a `Mu` given as M x K included, is [`Error::ShapeMismatch`] naming
/// the field, the declared and the found shape. A declared `M` other than N is
/// [`Error::DimensionMismatch`]; missing fields, non-numbers and numbers beyond f64 are
/// [`Error::Corrupt`]. The values are not validated as a model here (definiteness, priors summing
/// to 1, the certificate): `ds_models::LpvDs::new` does that.
pub fn parse_lpvds_json<const N: usize>(text: &str, file: &str) -> Result<LpvdsModel<N>, Error> {
    let corrupt = |reason: String| Error::Corrupt {
        file: file.to_string(),
        format: FORMAT,
        reason,
    };
    let doc: Value = serde_json::from_str(text).map_err(|e| corrupt(e.to_string()))?;
    let field = |names: &[&'static str]| -> Result<(&'static str, &Value), Error> {
        names
            .iter()
            .find_map(|n| doc.get(n).map(|v| (*n, v)))
            .ok_or_else(|| corrupt(format!("missing field {}", names[0])))
    };
    let size = |name: &'static str| -> Result<usize, Error> {
        let (_, v) = field(&[name])?;
        v.as_u64()
            .and_then(|n| usize::try_from(n).ok())
            .ok_or_else(|| corrupt(format!("field {name} is not a size ({v})")))
    };
    let k = size("K")?;
    let m = size("M")?;
    if m != N {
        return Err(Error::DimensionMismatch {
            file: file.to_string(),
            declared: m,
            expected: N,
        });
    }
    if k == 0 {
        return Err(corrupt(
            "K = 0: a model needs at least one component".into(),
        ));
    }
    // Every array's length is checked against the declared sizes before anything is built, and
    // the declared K must first match the priors, so no product below is of an unchecked size.
    let read = |names: &[&'static str], shape: &[usize]| -> Result<Vec<f64>, Error> {
        let (name, value) = field(names)?;
        array(value, name, shape, file)
    };
    let priors = read(&["Prior", "Priors"], &[k])?;
    let means = read(&["Mu"], &[k, m])?;
    let covariances = read(&["Sigma"], &[k, m, m])?;
    let matrices = read(&["A"], &[k, m, m])?;
    let attractor = read(&["attractor", "x_att"], &[m])?;
    let lyapunov_matrix = match doc.get("P") {
        Some(v) => Some(array(v, "P", &[m, m], file)?),
        None => None,
    };
    let matrix = |v: &[f64], c: usize| SMatrix::<f64, N, N>::from_fn(|i, j| v[(c * N + i) * N + j]);
    Ok(LpvdsModel {
        priors,
        means: (0..k)
            .map(|c| SVector::from_fn(|i, _| means[c * N + i]))
            .collect(),
        covariances: (0..k).map(|c| matrix(&covariances, c)).collect(),
        matrices: (0..k).map(|c| matrix(&matrices, c)).collect(),
        attractor: SVector::from_fn(|i, _| attractor[i]),
        lyapunov_matrix: lyapunov_matrix.map(|p| matrix(&p, 0)),
    })
}

/// The numbers of `value`, row-major, if it is nested to exactly `shape` or flat with the
/// product of `shape` entries.
fn array(
    value: &Value,
    name: &'static str,
    shape: &[usize],
    file: &str,
) -> Result<Vec<f64>, Error> {
    let corrupt = |reason: String| Error::Corrupt {
        file: file.to_string(),
        format: FORMAT,
        reason,
    };
    let found = nesting(value).ok_or_else(|| {
        corrupt(format!(
            "field {name} is not a rectangular array of numbers within f64"
        ))
    })?;
    let total = shape.iter().try_fold(1usize, |t, &d| t.checked_mul(d));
    let flat = found.len() == 1 && Some(found[0]) == total;
    if found != shape && !flat {
        return Err(Error::ShapeMismatch {
            file: file.to_string(),
            field: name,
            declared: shape.to_vec(),
            found,
        });
    }
    let mut out = Vec::with_capacity(found.iter().product());
    flatten(value, &mut out);
    Ok(out)
}

/// The shape of a rectangular nested array of finite numbers (a number: []), or None.
fn nesting(value: &Value) -> Option<Vec<usize>> {
    match value {
        Value::Number(n) => n.as_f64().filter(|x| x.is_finite()).map(|_| vec![]),
        Value::Array(items) => {
            let mut inner: Option<Vec<usize>> = None;
            for item in items {
                let shape = nesting(item)?;
                match &inner {
                    Some(s) if *s != shape => return None,
                    Some(_) => {}
                    None => inner = Some(shape),
                }
            }
            // An empty array has shape [0]; its inner shape is unknown and irrelevant.
            let mut shape = vec![items.len()];
            shape.extend(inner.unwrap_or_default());
            Some(shape)
        }
        _ => None,
    }
}

/// Appends the numbers of a nested array (checked by [`nesting`]) in row-major order.
fn flatten(value: &Value, out: &mut Vec<f64>) {
    match value {
        Value::Number(n) => out.extend(n.as_f64()),
        Value::Array(items) => items.iter().for_each(|v| flatten(v, out)),
        _ => {}
    }
}
