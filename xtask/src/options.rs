//! Command-line options of the commands: every value is parsed and range-checked where it is
//! read, and every error names the flag and the value at fault.

use anyhow::{anyhow, Result};
use std::ops::RangeInclusive;
use std::path::PathBuf;

/// An unknown command, option or argument: printed with the usage of the command.
#[derive(Debug)]
pub struct UsageError {
    /// What is wrong, one line.
    pub message: String,
    /// The usage text of the command, starting with `usage:`.
    pub usage: String,
}

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for UsageError {}

/// The options of one command, read flag by flag.
pub struct Options<'a> {
    args: &'a [String],
    next: usize,
    seen: Vec<&'a str>,
    usage: &'static str,
}

impl<'a> Options<'a> {
    /// The options `args` of a command whose usage text is `usage`.
    pub fn new(args: &'a [String], usage: &'static str) -> Self {
        Self {
            args,
            next: 0,
            seen: Vec::new(),
            usage,
        }
    }

    /// The next flag, `None` after the last. A word that is not a flag and a flag given twice are
    /// errors.
    pub fn flag(&mut self) -> Result<Option<&'a str>> {
        let Some(arg) = self.args.get(self.next) else {
            return Ok(None);
        };
        self.next += 1;
        if !arg.starts_with("--") {
            return Err(self.usage_error(format!("unexpected argument `{arg}`")));
        }
        if self.seen.contains(&arg.as_str()) {
            return Err(anyhow!("{arg}: given twice"));
        }
        self.seen.push(arg);
        Ok(Some(arg))
    }

    /// The value after `flag`: missing, empty, or another flag is an error.
    pub fn value(&mut self, flag: &str) -> Result<&'a str> {
        match self.args.get(self.next) {
            None => Err(anyhow!("{flag}: missing value")),
            Some(v) if v.starts_with("--") => {
                Err(anyhow!("{flag}: missing value (found the option `{v}`)"))
            }
            Some(v) if v.is_empty() => Err(anyhow!("{flag}: empty value")),
            Some(v) => {
                self.next += 1;
                Ok(v)
            }
        }
    }

    /// The value after `flag` as a path.
    pub fn path(&mut self, flag: &str) -> Result<PathBuf> {
        self.value(flag).map(PathBuf::from)
    }

    /// The error for an option the command does not know, with its usage.
    pub fn unknown(&self, flag: &str) -> anyhow::Error {
        self.usage_error(format!("unknown option `{flag}`"))
    }

    fn usage_error(&self, message: String) -> anyhow::Error {
        anyhow::Error::new(UsageError {
            message,
            usage: format!("usage:\n{}", self.usage),
        })
    }
}

/// A seed: any non-negative integer that fits 64 bits.
pub fn seed(flag: &str, text: &str) -> Result<u64> {
    text.parse()
        .map_err(|_| anyhow!("{flag}: expected a non-negative integer, found `{text}`"))
}

/// A count in `range` (its limits are documented in the usage text).
pub fn count(flag: &str, text: &str, range: RangeInclusive<usize>) -> Result<usize> {
    match text.parse::<usize>() {
        Ok(n) if range.contains(&n) => Ok(n),
        _ => Err(anyhow!(
            "{flag}: expected an integer from {} to {}, found `{text}`",
            range.start(),
            range.end()
        )),
    }
}

/// Which real numbers a flag takes (all finite: NaN and infinities are always rejected).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reals {
    /// x > 0.
    Positive,
    /// 0 < x <= the bound.
    PositiveAtMost(f64),
    /// 0 <= x <= the bound.
    NonNegativeAtMost(f64),
}

/// A finite real number in `reals`.
pub fn real(flag: &str, text: &str, reals: Reals) -> Result<f64> {
    let value = text.parse::<f64>().ok().filter(|v| v.is_finite());
    let fits = |v: f64| match reals {
        Reals::Positive => v > 0.0,
        Reals::PositiveAtMost(max) => v > 0.0 && v <= max,
        Reals::NonNegativeAtMost(max) => (0.0..=max).contains(&v),
    };
    match value {
        Some(v) if fits(v) => Ok(v),
        _ => {
            let expected = match reals {
                Reals::Positive => "a finite number > 0".to_string(),
                Reals::PositiveAtMost(max) => format!("a number > 0 and <= {max}"),
                Reals::NonNegativeAtMost(max) => format!("a number >= 0 and <= {max}"),
            };
            Err(anyhow!("{flag}: expected {expected}, found `{text}`"))
        }
    }
}

/// A LASA shape name (`--shape`).
pub fn lasa_shape(flag: &str, text: &str) -> Result<String> {
    if datasets::LASA_SHAPES.contains(&text) {
        Ok(text.to_string())
    } else {
        Err(anyhow!(
            "{flag}: unknown LASA shape `{text}`; known: {}",
            datasets::LASA_SHAPES.join(", ")
        ))
    }
}
