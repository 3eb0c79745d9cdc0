//! The LASA Handwriting Dataset: original MATLAB v5 files, converted to SI at load time.

use crate::source::{Dataset, Provenance, Source};
use crate::Error;
use nalgebra::Vector2;

/// The 30 shapes (file stems).
pub const LASA_SHAPES: [&str; 30] = [
    "Angle",
    "BendedLine",
    "CShape",
    "DoubleBendedLine",
    "GShape",
    "heee",
    "JShape",
    "JShape_2",
    "Khamesh",
    "Leaf_1",
    "Leaf_2",
    "Line",
    "LShape",
    "Multi_Models_1",
    "Multi_Models_2",
    "Multi_Models_3",
    "Multi_Models_4",
    "NShape",
    "PShape",
    "RShape",
    "Saeghe",
    "Sharpc",
    "Sine",
    "Snake",
    "Spoon",
    "Sshape",
    "Trapezoid",
    "Worm",
    "WShape",
    "Zshape",
];

/// The unit conversion applied: LASA is in millimetres (the literature's convention; the files do
/// not say), the library works in metres.
pub const LASA_UNIT: f64 = 1e-3;

/// One demonstration, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Demonstration {
    /// Sample times (s).
    pub times: Vec<f64>,
    /// Positions (m).
    pub positions: Vec<Vector2<f64>>,
    /// Velocities (m/s), as stored in the file (converted).
    pub velocities: Vec<Vector2<f64>>,
}

/// A LASA shape: its demonstrations and where the file came from.
#[derive(Clone, Debug, PartialEq)]
pub struct LasaShape {
    /// The shape's name.
    pub name: String,
    /// The demonstrations (7 in every shape of the dataset).
    pub demonstrations: Vec<Demonstration>,
    /// The sampling interval stored in the file (s).
    pub dt: f64,
    /// The file read.
    pub provenance: Provenance,
}

/// Loads a shape from the source (local folder, cache or first-use download).
pub fn load_lasa(name: &str, source: &Source) -> Result<LasaShape, Error> {
    if !LASA_SHAPES.contains(&name) {
        return Err(Error::UnknownName {
            dataset: "LASA",
            name: name.to_string(),
            known: LASA_SHAPES.join(", "),
        });
    }
    let file = format!("{name}.mat");
    let (bytes, provenance) = source.fetch(Dataset::Lasa, &file)?;
    let (demonstrations, dt) = parse_lasa(&bytes, &file)?;
    Ok(LasaShape {
        name: name.to_string(),
        demonstrations,
        dt,
        provenance,
    })
}

/// Parses a LASA `.mat` file's bytes (`file` names it in errors): the cell array `demos` of
/// structs with `pos`, `vel` (2 x n, mm and mm/s) and `t` (1 x n, s), and `dt`.
pub fn parse_lasa(bytes: &[u8], file: &str) -> Result<(Vec<Demonstration>, f64), Error> {
    let corrupt = |reason: String| Error::Corrupt {
        file: file.to_string(),
        format: "LASA MAT v5",
        reason,
    };
    // The MAT parser is a dependency; a malformed file must still be a typed error, so a panic
    // inside it is caught and reported as corruption.
    let parsed = std::panic::catch_unwind(|| matrw::load_matfile_from_u8(bytes))
        .map_err(|_| corrupt("the MAT parser failed on this input".into()))?;
    let mat = parsed.map_err(|e| corrupt(format!("{e:?}")))?;
    let demos = &mat["demos"];
    let count = demos.dim().iter().product::<usize>();
    if count == 0 {
        return Err(corrupt("no `demos` cell array".into()));
    }
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        let d = &demos[k];
        let field = |name: &str| -> Result<Vec<f64>, Error> {
            d[name]
                .to_vec_f64()
                .ok_or_else(|| corrupt(format!("demonstration {k} has no numeric `{name}`")))
        };
        let (pos, vel, t) = (field("pos")?, field("vel")?, field("t")?);
        let n = t.len();
        if n < 2 || pos.len() != 2 * n || vel.len() != 2 * n {
            return Err(corrupt(format!(
                "demonstration {k}: pos has {}, vel {}, t {} values (expected 2n, 2n, n)",
                pos.len(),
                vel.len(),
                n
            )));
        }
        if pos.iter().chain(&vel).chain(&t).any(|v| !v.is_finite()) {
            return Err(corrupt(format!("demonstration {k} has non-finite values")));
        }
        // Column-major 2 x n: (x_i, y_i) are consecutive.
        let to_points = |v: &[f64]| {
            v.chunks_exact(2)
                .map(|c| Vector2::new(c[0], c[1]) * LASA_UNIT)
                .collect::<Vec<_>>()
        };
        out.push(Demonstration {
            times: t,
            positions: to_points(&pos),
            velocities: to_points(&vel),
        });
    }
    let dt = mat["dt"]
        .to_f64()
        .ok_or_else(|| corrupt("no scalar `dt`".into()))?;
    Ok((out, dt))
}
