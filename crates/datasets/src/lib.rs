//! The demonstration datasets of the paper, read from their original files and converted to SI.
//!
//! - LASA Handwriting (Khansari-Zadeh and Billard): 30 planar shapes, 7 demonstrations each, the
//!   original MATLAB v5 `.mat` files (compressed elements, a cell array of structs), in mm:
//!   [`load_lasa`] returns positions in metres and velocities in m/s.
//! - CLFD RobotTasks (Auddy et al.): SE(3) demonstrations on a Franka, `.npy` files of shape
//!   (9, 1000, 7) with position (cm, as the source's values suggest) and a scalar-first unit
//!   quaternion: [`load_clfd`] returns metres and unit quaternions.
//!
//! - Models of the public Python `lpvds` package (JSON): [`parse_lpvds_json`] reads the arrays
//!   in the layout the declared sizes `K` and `M` give (never guessed from the arrays' shapes).
//!
//! Neither dataset may be redistributed, so nothing is bundled: a [`Source`] finds a file in a
//! local folder (`--data-dir` or `DSREACH_DATA_DIR`, laid out as `<dir>/lasa/<Shape>.mat` and
//! `<dir>/clfd/<task>.npy`), else in the cache (`DSREACH_CACHE_DIR`, else `$XDG_CACHE_HOME/dsreach`
//! or `~/.cache/dsreach`), else downloads it once from the dataset's official repository into
//! the cache. Every file is checked against the SHA-256 of the known copies: a mismatch warns and
//! names the file ([`Checksum::Mismatch`]). Offline with nothing cached is a clear error, and so
//! is a data folder that is a file or does not exist ([`Error::DataDirNotAFolder`]).
//!
//! The readers are written here (a level-5 MAT reader and an NPY reader) and never trust a
//! header: every declared length, dimension and shape is checked, without overflow, against the
//! bytes really present before anything is allocated, files are at most [`MAX_FILE_BYTES`] and
//! MAT decompression stops at [`MAX_DECOMPRESSED_BYTES`]. Any malformed file is
//! [`Error::Corrupt`] naming the file and the defect in one line; nothing panics or prints.
//!
//! [`test_data`] is the one rule for tests that need these files (skip with a message naming
//! `DSREACH_DATA_DIR`, or fail under `DSREACH_REQUIRE_DATA=1`).
//!
//! Invariant: this crate (with franka-bridge) is the only one that does file or network I/O.
//!
//! # Examples
//! ```no_run
//! let source = datasets::Source::from_env();
//! let shape = datasets::load_lasa("JShape", &source)?;
//! assert_eq!(shape.demonstrations.len(), 7);
//! println!("{} from {}", shape.name, shape.provenance.path.display());
//! # Ok::<(), datasets::Error>(())
//! ```

mod checksums;
mod clfd;
mod error;
mod lasa;
mod lpvds;
mod mat5;
mod npy;
mod source;
pub mod test_data;

/// The largest dataset file read or downloaded (64 MiB; the largest known file, a CLFD task, is
/// about 0.5 MB): a larger file is [`Error::TooLarge`] before anything is read into memory.
pub const MAX_FILE_BYTES: usize = 64 * 1024 * 1024;

pub use clfd::{load_clfd, parse_clfd, PoseDemonstration, CLFD_DT, CLFD_TASKS, CLFD_UNIT};
pub use error::Error;
pub use lasa::{load_lasa, parse_lasa, Demonstration, LasaShape, LASA_SHAPES, LASA_UNIT};
pub use lpvds::{load_lpvds_json, parse_lpvds_json, LpvdsModel};
pub use mat5::MAX_DECOMPRESSED_BYTES;
pub use source::{Checksum, Dataset, Provenance, Source};
