//! The CLFD RobotTasks dataset: `.npy` files of SE(3) demonstrations, converted to SI.

use crate::source::{Dataset, Provenance, Source};
use crate::{npy, Error};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// The four tasks (file stems).
pub const CLFD_TASKS: [&str; 4] = ["openbox", "bottle2shelf", "platestandingtolying", "pouring"];

/// The unit conversion applied to positions: the stored values (about 18 to 51) look like
/// centimetres; the source does not say. Recorded here so every consumer can see the assumption.
pub const CLFD_UNIT: f64 = 1e-2;

/// The sample period assumed (s): the files store no time; we read the 1000 samples of a
/// demonstration as 10 s at 100 Hz. Recorded here, like [`CLFD_UNIT`], so every consumer uses
/// the same time base.
pub const CLFD_DT: f64 = 0.01;

/// One SE(3) demonstration, positions in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseDemonstration {
    /// End-effector positions (m).
    pub positions: Vec<Vector3<f64>>,
    /// End-effector orientations.
    pub orientations: Vec<UnitQuaternion<f64>>,
}

impl PoseDemonstration {
    /// The samples as poses (position in metres, orientation); a sample missing in either list
    /// (mismatched lengths) is dropped from the end.
    pub fn poses(&self) -> Vec<Isometry3<f64>> {
        self.positions
            .iter()
            .zip(&self.orientations)
            .map(|(p, q)| Isometry3::from_parts(Translation3::from(*p), *q))
            .collect()
    }
}

/// Loads a task's demonstrations (9 per task) and where the file came from.
pub fn load_clfd(
    task: &str,
    source: &Source,
) -> Result<(Vec<PoseDemonstration>, Provenance), Error> {
    if !CLFD_TASKS.contains(&task) {
        return Err(Error::UnknownName {
            dataset: "CLFD",
            name: task.to_string(),
            known: CLFD_TASKS.join(", "),
        });
    }
    let file = format!("{task}.npy");
    let (bytes, provenance) = source.fetch(Dataset::Clfd, &file)?;
    Ok((parse_clfd(&bytes, &file)?, provenance))
}

/// Parses a CLFD `.npy` file: float64, shape (demos, steps, 7) with px, py, pz, qw, qx, qy, qz.
///
/// The header is never trusted: its shape must match the data that follows it exactly (computed
/// without overflow), so nothing larger than the file is allocated; a file over
/// [`MAX_FILE_BYTES`](crate::MAX_FILE_BYTES) is [`Error::TooLarge`]. Anything malformed (shape,
/// data type, non-finite values, quaternions off the unit sphere by more than 1e-3) is
/// [`Error::Corrupt`] with a one-line reason.
pub fn parse_clfd(bytes: &[u8], file: &str) -> Result<Vec<PoseDemonstration>, Error> {
    if bytes.len() > crate::MAX_FILE_BYTES {
        return Err(Error::TooLarge {
            path: file.into(),
            bytes: bytes.len() as u64,
            limit: crate::MAX_FILE_BYTES,
        });
    }
    let corrupt = |reason: String| Error::Corrupt {
        file: file.to_string(),
        format: "CLFD .npy",
        reason,
    };
    let npy = npy::parse(bytes).map_err(|d| corrupt(d.0))?;
    let shape = npy.shape;
    if shape.len() != 3 || shape[2] != 7 || shape[0] == 0 || shape[1] == 0 {
        return Err(corrupt(format!(
            "shape {shape:?}, expected (demos, steps, 7) with demos, steps >= 1"
        )));
    }
    let values = npy.values;
    let (demos, steps) = (shape[0], shape[1]);
    let mut out = Vec::with_capacity(demos);
    for d in 0..demos {
        let mut positions = Vec::with_capacity(steps);
        let mut orientations = Vec::with_capacity(steps);
        for s in 0..steps {
            let r = &values[(d * steps + s) * 7..(d * steps + s + 1) * 7];
            if let Some(k) = r.iter().position(|v| !v.is_finite()) {
                const NAMES: [&str; 7] = ["px", "py", "pz", "qw", "qx", "qy", "qz"];
                return Err(corrupt(format!(
                    "demo {d}, step {s}: {} is not finite ({})",
                    NAMES[k], r[k]
                )));
            }
            let q = Quaternion::new(r[3], r[4], r[5], r[6]);
            if (q.norm() - 1.0).abs() > 1e-3 {
                return Err(corrupt(format!(
                    "demo {d}, step {s}: quaternion norm {}",
                    q.norm()
                )));
            }
            positions.push(Vector3::new(r[0], r[1], r[2]) * CLFD_UNIT);
            orientations.push(UnitQuaternion::from_quaternion(q));
        }
        out.push(PoseDemonstration {
            positions,
            orientations,
        });
    }
    Ok(out)
}
