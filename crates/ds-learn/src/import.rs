//! Import of the public Python `lpvds` package's model output.

use crate::stability::common_lyapunov;
use crate::Error;
use ds_models::LpvDsParameters;
use nalgebra::{Matrix2, Vector2};
use serde_json::Value;

fn numbers(v: &Value) -> Option<Vec<f64>> {
    match v {
        Value::Number(n) => n.as_f64().map(|x| vec![x]),
        Value::Array(a) => a
            .iter()
            .map(numbers)
            .collect::<Option<Vec<_>>>()
            .map(|v| v.concat()),
        _ => None,
    }
}

fn field<'a>(doc: &'a Value, names: &[&str]) -> Result<&'a Value, Error> {
    names
        .iter()
        .find_map(|n| doc.get(n))
        .ok_or_else(|| Error::Json(format!("missing field {}", names[0])))
}

/// Reads the JSON written by the Python `lpvds` package (fields `K`, `M`, `Prior`, `Mu`, `Sigma`,
/// `A`, `attractor`, optional `P`; `Mu` as K x M or M x K (K x M assumed when K = M), `Sigma` and
/// `A` as K x M x M). When `P`
/// is absent a common Lyapunov matrix is found by [`crate::common_lyapunov`], or the import is
/// refused with [`Error::NoCommonLyapunov`]. Only M = 2 is supported.
pub fn import_lpvds_json(text: &str) -> Result<LpvDsParameters<2>, Error> {
    let doc: Value = serde_json::from_str(text).map_err(|e| Error::Json(e.to_string()))?;
    let bad = |what: &str| Error::Json(format!("field {what} has the wrong shape"));
    let k = field(&doc, &["K"])?.as_u64().ok_or_else(|| bad("K"))? as usize;
    let m = field(&doc, &["M"])?.as_u64().ok_or_else(|| bad("M"))? as usize;
    if m != 2 {
        return Err(Error::UnsupportedDimension { found: m });
    }
    if k == 0 {
        return Err(Error::Json(
            "K = 0: a model needs at least one component".into(),
        ));
    }
    let priors = numbers(field(&doc, &["Prior", "Priors"])?).ok_or_else(|| bad("Prior"))?;
    let mu_value = field(&doc, &["Mu"])?;
    let mu = numbers(mu_value).ok_or_else(|| bad("Mu"))?;
    let sigma = numbers(field(&doc, &["Sigma"])?).ok_or_else(|| bad("Sigma"))?;
    let a = numbers(field(&doc, &["A"])?).ok_or_else(|| bad("A"))?;
    let attractor =
        numbers(field(&doc, &["attractor", "x_att"])?).ok_or_else(|| bad("attractor"))?;
    // K is checked against the priors first, so the products below are of real lengths.
    if priors.len() != k
        || mu.len() != k * m
        || sigma.len() != k * m * m
        || a.len() != k * m * m
        || attractor.len() != m
    {
        return Err(Error::Json(format!(
            "sizes do not match K = {k}, M = {m}: Prior {}, Mu {}, Sigma {}, A {}, attractor {}",
            priors.len(),
            mu.len(),
            sigma.len(),
            a.len(),
            attractor.len()
        )));
    }
    // Mu given as M rows of K (column per component) or K rows of M.
    let column_per_component = mu_value
        .as_array()
        .is_some_and(|rows| rows.len() == m && m != k);
    let means = (0..k)
        .map(|c| {
            if column_per_component {
                Vector2::new(mu[c], mu[k + c])
            } else {
                Vector2::new(mu[2 * c], mu[2 * c + 1])
            }
        })
        .collect();
    let block =
        |v: &[f64], c: usize| Matrix2::new(v[4 * c], v[4 * c + 1], v[4 * c + 2], v[4 * c + 3]);
    let matrices: Vec<Matrix2<f64>> = (0..k).map(|c| block(&a, c)).collect();
    let lyapunov_matrix = match doc.get("P").and_then(numbers) {
        Some(p) if p.len() == 4 => Matrix2::new(p[0], p[1], p[2], p[3]),
        Some(_) => return Err(bad("P")),
        None => common_lyapunov(&matrices)?,
    };
    Ok(LpvDsParameters {
        priors,
        means,
        covariances: (0..k).map(|c| block(&sigma, c)).collect(),
        matrices,
        attractor: Vector2::new(attractor[0], attractor[1]),
        lyapunov_matrix,
    })
}
