//! The error type of the datasets crate.

use std::path::PathBuf;

/// Why a dataset file could not be had or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The name is not one of the dataset's files.
    #[error("unknown {dataset} entry `{name}`; known: {known}")]
    UnknownName {
        /// Which dataset.
        dataset: &'static str,
        /// The name asked for.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
    /// The file is neither in the local folder nor in the cache, and downloading it failed.
    #[error("{file} is not available: not in {searched}, and the download from {url} failed ({reason}). Offline? Point DSREACH_DATA_DIR (or --data-dir) at a folder with {layout}")]
    Unavailable {
        /// The file.
        file: String,
        /// Where it was looked for.
        searched: String,
        /// The download address.
        url: String,
        /// Why the download failed.
        reason: String,
        /// The expected layout of a local folder.
        layout: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not in the expected format.
    #[error("{file} is not a valid {format} file: {reason}")]
    Corrupt {
        /// The file.
        file: String,
        /// The expected format.
        format: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A file is larger than any dataset file this crate reads.
    #[error("{path} is {bytes} bytes, over the limit of {limit} bytes for a dataset file")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size.
        bytes: u64,
        /// [`crate::MAX_FILE_BYTES`].
        limit: usize,
    },
    /// The local data folder (`--data-dir` / `DSREACH_DATA_DIR`) is not a folder.
    #[error("the data folder {path} (--data-dir / DSREACH_DATA_DIR) {problem}")]
    DataDirNotAFolder {
        /// The path given.
        path: PathBuf,
        /// What is there instead: "is a file, not a folder" or "does not exist".
        problem: &'static str,
    },
    /// A file tests or examples need is not in the data folder (see [`crate::test_data`]).
    #[error("{path} not found (set DSREACH_DATA_DIR to the data folder)")]
    MissingFile {
        /// The path looked for.
        path: PathBuf,
    },
    /// A model file declares sizes that its arrays do not have (e.g. `Mu` given as M x K where the
    /// declared `K` and `M` make it K x M).
    #[error("{file}: field {field} has shape {found:?}, but the declared sizes make it {declared:?} (or flat with as many entries)")]
    ShapeMismatch {
        /// The file.
        file: String,
        /// The field.
        field: &'static str,
        /// The shape the declared sizes give.
        declared: Vec<usize>,
        /// The shape of the array in the file.
        found: Vec<usize>,
    },
    /// A model file's declared state dimension is not the one asked for.
    #[error("{file} declares a {declared}-D model, a {expected}-D one was asked for")]
    DimensionMismatch {
        /// The file.
        file: String,
        /// The declared dimension (`M`).
        declared: usize,
        /// The dimension asked for.
        expected: usize,
    },
}
