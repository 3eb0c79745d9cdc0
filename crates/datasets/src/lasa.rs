//! The LASA Handwriting Dataset: original MATLAB level-5 files (read by our own `mat5` reader),
//! converted to SI at load time.

use crate::mat5::{Array, Defect, MatFile};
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
/// structs with `pos`, `vel` (2 x n, mm and mm/s) and `t` (1 x n, s, increasing), and the scalar
/// `dt` (s, positive).
///
/// Any malformed input (truncated, not a level-5 MAT file, a missing or misshapen variable,
/// non-finite values, lengths that the bytes cannot hold, more than
/// [`MAX_DECOMPRESSED_BYTES`](crate::MAX_DECOMPRESSED_BYTES) once decompressed) is
/// [`Error::Corrupt`] with a one-line reason; nothing panics and nothing is printed.
pub fn parse_lasa(bytes: &[u8], file: &str) -> Result<(Vec<Demonstration>, f64), Error> {
    if bytes.len() > crate::MAX_FILE_BYTES {
        return Err(Error::TooLarge {
            path: file.into(),
            bytes: bytes.len() as u64,
            limit: crate::MAX_FILE_BYTES,
        });
    }
    let corrupt = |reason: String| Error::Corrupt {
        file: file.to_string(),
        format: "LASA MAT v5",
        reason,
    };
    let from = |d: Defect| corrupt(d.0);
    let mat = MatFile::parse(bytes).map_err(from)?;
    let variable = |name: &str| -> Result<Array<'_>, Error> {
        match mat.variable(name) {
            Some(v) => v.map_err(from),
            None => Err(corrupt(format!(
                "no variable `{name}` (the file holds: {})",
                match mat.names() {
                    names if names.is_empty() => "nothing".to_string(),
                    names => names.join(", "),
                }
            ))),
        }
    };
    let demos = variable("demos")?;
    let mut out = Vec::new();
    for (k, cell) in demos.cells("`demos`").map_err(from)?.enumerate() {
        let cell = cell.map_err(from)?;
        let what = format!("demonstration {k}");
        let field = |name: &str, rows: usize| -> Result<(Vec<f64>, usize), Error> {
            let place = format!("{what}: `{name}`");
            let array = cell
                .field(0, name, &what)
                .map_err(from)?
                .ok_or_else(|| corrupt(format!("{what} has no field `{name}`")))?;
            let values = array.numbers(&place).map_err(from)?;
            if array.dims.len() != 2 || array.dims[0] != rows {
                return Err(corrupt(format!(
                    "{place} has dimensions {:?}, expected {rows} x n",
                    array.dims
                )));
            }
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(corrupt(format!(
                    "{place}: value {i} is not finite ({})",
                    values[i]
                )));
            }
            Ok((values, array.dims[1]))
        };
        let (t, n) = field("t", 1)?;
        let (pos, n_pos) = field("pos", 2)?;
        let (vel, n_vel) = field("vel", 2)?;
        if n < 2 || n_pos != n || n_vel != n {
            return Err(corrupt(format!(
                "{what}: `t` has {n} samples, `pos` {n_pos}, `vel` {n_vel} (expected the same n >= 2)"
            )));
        }
        if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
            return Err(corrupt(format!(
                "{what}: `t` does not increase at sample {} ({} then {})",
                i + 1,
                t[i],
                t[i + 1]
            )));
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
    if out.is_empty() {
        return Err(corrupt(format!(
            "`demos` holds no demonstration (dimensions {:?})",
            demos.dims
        )));
    }
    let dt_array = variable("dt")?;
    let dt = match dt_array.numbers("`dt`").map_err(from)?.as_slice() {
        [dt] if dt.is_finite() && *dt > 0.0 => *dt,
        [dt] => {
            return Err(corrupt(format!(
                "`dt` is {dt}, expected a positive time step (s)"
            )))
        }
        values => {
            return Err(corrupt(format!(
                "`dt` has {} values, expected one",
                values.len()
            )))
        }
    };
    Ok((out, dt))
}
