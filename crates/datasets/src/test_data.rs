//! The one rule for tests and examples that need data not in the repository (LASA, CLFD, the FR3
//! URDF): read it from the data folder or the cache, never download it, and when it is missing
//! either skip with one line naming the variable to set or, under `DSREACH_REQUIRE_DATA=1` (what
//! `.ci/run` sets), fail.
//!
//! ```no_run
//! // In a test:
//! let source = datasets::test_data::source();
//! let Some(shape) = datasets::test_data::or_skip(datasets::load_lasa("JShape", &source)).unwrap()
//! else {
//!     return; // skipped, one line printed
//! };
//! assert_eq!(shape.demonstrations.len(), 7);
//! ```

use crate::{Error, Source};
use std::path::PathBuf;

/// The variable naming the local data folder (`<dir>/lasa/`, `<dir>/clfd/`, `<dir>/robots/`).
pub const DATA_DIR_VARIABLE: &str = "DSREACH_DATA_DIR";

/// The variable that turns a missing dataset from a skip into a failure when set to `1`.
pub const REQUIRE_VARIABLE: &str = "DSREACH_REQUIRE_DATA";

/// Whether a missing dataset is a failure: `DSREACH_REQUIRE_DATA=1`.
pub fn required() -> bool {
    std::env::var(REQUIRE_VARIABLE).as_deref() == Ok("1")
}

/// The data folder: `DSREACH_DATA_DIR` if set (and not empty), else none (the cache alone is
/// searched). No folder is guessed: `.ci/run` sets the variable.
pub fn data_dir() -> Option<PathBuf> {
    std::env::var_os(DATA_DIR_VARIABLE)
        .filter(|dir| !dir.is_empty())
        .map(PathBuf::from)
}

/// A source for tests: [`data_dir`], then the cache (`DSREACH_CACHE_DIR`, as
/// [`Source::from_env`]), no download.
pub fn source() -> Source {
    Source {
        data_dir: data_dir(),
        allow_download: false,
        ..Source::from_env()
    }
}

/// `Some(value)`, or `None` after printing one line naming the missing file and
/// `DSREACH_DATA_DIR` when the data is not available ([`Error::Unavailable`] or
/// [`Error::MissingFile`]) and [`required`] is false. Every other error, and a missing file when
/// [`required`], is returned.
pub fn or_skip<T>(result: Result<T, Error>) -> Result<Option<T>, Error> {
    match result {
        Ok(value) => Ok(Some(value)),
        Err(e @ (Error::Unavailable { .. } | Error::MissingFile { .. })) if !required() => {
            let what = match &e {
                Error::Unavailable { file, searched, .. } => format!("{file} not in {searched}"),
                Error::MissingFile { path } => format!("{} not found", path.display()),
                _ => e.to_string(),
            };
            eprintln!(
                "skipped: {what} (set {DATA_DIR_VARIABLE} to the data folder; \
                 {REQUIRE_VARIABLE}=1 makes this a failure)"
            );
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

/// The path of `relative` (e.g. `robots/fr3.urdf`) inside [`data_dir`], if it is a file there;
/// else [`Error::MissingFile`] (naming the path looked for, or `relative` alone when
/// `DSREACH_DATA_DIR` is not set). Pass the result to [`or_skip`].
pub fn file(relative: &str) -> Result<PathBuf, Error> {
    let path = match data_dir() {
        Some(dir) => dir.join(relative),
        None => PathBuf::from(relative),
    };
    if data_dir().is_some() && path.is_file() {
        Ok(path)
    } else {
        Err(Error::MissingFile { path })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn other_errors_are_never_skipped() {
        let corrupt = Error::Corrupt {
            file: "x.mat".into(),
            format: "MAT",
            reason: "test".into(),
        };
        assert!(matches!(
            or_skip::<()>(Err(corrupt)),
            Err(Error::Corrupt { .. })
        ));
        assert_eq!(or_skip(Ok(3)).unwrap(), Some(3));
    }
}
