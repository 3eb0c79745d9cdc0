//! Where dataset files come from: a local folder, the cache, or a first-use download.

use crate::{checksums, Error, MAX_FILE_BYTES};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// The two datasets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dataset {
    /// LASA Handwriting, `.mat` files.
    Lasa,
    /// CLFD RobotTasks, `.npy` files.
    Clfd,
}

impl Dataset {
    /// The folder name under a data folder or the cache.
    pub fn folder(self) -> &'static str {
        match self {
            Dataset::Lasa => "lasa",
            Dataset::Clfd => "clfd",
        }
    }

    /// The official repository folder files are downloaded from (raw file access).
    pub fn default_base_url(self) -> &'static str {
        match self {
            Dataset::Lasa => {
                "https://raw.githubusercontent.com/epfl-lasa/LASAHandwritingDataset/master/DataSet/"
            }
            Dataset::Clfd => {
                "https://raw.githubusercontent.com/sayantanauddy/clfd/main/datasets/robottasks/pos_ori/"
            }
        }
    }

    fn checksums(self) -> &'static [(&'static str, &'static str)] {
        match self {
            Dataset::Lasa => checksums::LASA,
            Dataset::Clfd => checksums::CLFD,
        }
    }
}

/// How a file's SHA-256 compared with the known copy's.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Checksum {
    /// Equal to the known copy's.
    Verified,
    /// Different (a warning was printed naming the file); the file is used anyway.
    Mismatch {
        /// The known SHA-256.
        expected: String,
        /// The file's SHA-256.
        found: String,
    },
    /// No checksum is known for this file.
    Unknown,
}

/// Where a loaded file came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Provenance {
    /// The file read.
    pub path: PathBuf,
    /// Whether it was downloaded by this call.
    pub downloaded: bool,
    /// Its checksum against the known copy.
    pub checksum: Checksum,
}

/// Where to look for dataset files, and where to download them from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Source {
    /// A local folder with `lasa/` and `clfd/` inside, used first (no download).
    pub data_dir: Option<PathBuf>,
    /// The cache folder for downloads (`lasa/`, `clfd/` inside).
    pub cache_dir: PathBuf,
    /// Download base addresses (a file's URL is base + file name); `None` uses the official
    /// repositories.
    pub lasa_url: Option<String>,
    /// Download base address of CLFD files.
    pub clfd_url: Option<String>,
    /// Whether downloading is allowed at all.
    pub allow_download: bool,
}

impl Source {
    /// From the environment: `DSREACH_DATA_DIR` (local folder), `DSREACH_CACHE_DIR` (cache, else
    /// `$XDG_CACHE_HOME/dsreach`, else `~/.cache/dsreach`), downloads allowed.
    pub fn from_env() -> Self {
        let data_dir = std::env::var_os("DSREACH_DATA_DIR").map(PathBuf::from);
        let cache_dir = std::env::var_os("DSREACH_CACHE_DIR")
            .map(PathBuf::from)
            .or_else(|| {
                std::env::var_os("XDG_CACHE_HOME").map(|d| PathBuf::from(d).join("dsreach"))
            })
            .or_else(|| {
                std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache").join("dsreach"))
            })
            .unwrap_or_else(|| PathBuf::from(".dsreach-cache"));
        Self {
            data_dir,
            cache_dir,
            lasa_url: None,
            clfd_url: None,
            allow_download: true,
        }
    }

    /// The same source with a local data folder (the `--data-dir` flag).
    pub fn with_data_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.data_dir = Some(dir.into());
        self
    }

    fn base_url(&self, dataset: Dataset) -> String {
        let custom = match dataset {
            Dataset::Lasa => &self.lasa_url,
            Dataset::Clfd => &self.clfd_url,
        };
        custom
            .clone()
            .unwrap_or_else(|| dataset.default_base_url().to_string())
    }

    /// Checks the local data folder, if one is set: it must be an existing folder
    /// ([`Error::DataDirNotAFolder`] otherwise). [`Source::fetch`] calls it first; callers may call
    /// it up front to report a wrong `--data-dir` before any work.
    pub fn check_data_dir(&self) -> Result<(), Error> {
        let Some(dir) = &self.data_dir else {
            return Ok(());
        };
        let problem = match std::fs::metadata(dir) {
            Ok(m) if m.is_dir() => return Ok(()),
            Ok(_) => "is a file, not a folder",
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => "does not exist",
            Err(source) => {
                return Err(Error::Io {
                    path: dir.clone(),
                    source,
                })
            }
        };
        Err(Error::DataDirNotAFolder {
            path: dir.clone(),
            problem,
        })
    }

    /// The bytes of `file` of `dataset`: from the local folder, else the cache, else downloaded
    /// into the cache. Each is checked against the known checksum. A local folder that is not a
    /// folder is an error ([`Source::check_data_dir`]); one without the dataset's subfolder or
    /// file falls through to the cache. Files over [`MAX_FILE_BYTES`] are [`Error::TooLarge`].
    pub fn fetch(&self, dataset: Dataset, file: &str) -> Result<(Vec<u8>, Provenance), Error> {
        self.check_data_dir()?;
        let mut searched = Vec::new();
        let mut candidates = Vec::new();
        if let Some(dir) = &self.data_dir {
            candidates.push(dir.join(dataset.folder()).join(file));
        }
        let cached = self.cache_dir.join(dataset.folder()).join(file);
        candidates.push(cached.clone());
        for path in candidates {
            if path.is_file() {
                let bytes = read(&path)?;
                let checksum = check(dataset, file, &bytes, &path);
                return Ok((
                    bytes,
                    Provenance {
                        path,
                        downloaded: false,
                        checksum,
                    },
                ));
            }
            searched.push(path.display().to_string());
        }
        let url = format!("{}{}", self.base_url(dataset), file);
        let unavailable = |reason: String| Error::Unavailable {
            file: file.to_string(),
            searched: searched.join(", "),
            url: url.clone(),
            reason,
            layout: format!("{}/{}", dataset.folder(), file),
        };
        if !self.allow_download {
            return Err(unavailable("downloads are disabled".into()));
        }
        let bytes = download(&url).map_err(unavailable)?;
        if let Some(parent) = cached.parent() {
            std::fs::create_dir_all(parent).map_err(|source| Error::Io {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        // Write to a temporary name first so an interrupted download never looks complete.
        let partial = cached.with_extension("partial");
        std::fs::write(&partial, &bytes).map_err(|source| Error::Io {
            path: partial.clone(),
            source,
        })?;
        std::fs::rename(&partial, &cached).map_err(|source| Error::Io {
            path: cached.clone(),
            source,
        })?;
        let checksum = check(dataset, file, &bytes, &cached);
        Ok((
            bytes,
            Provenance {
                path: cached,
                downloaded: true,
                checksum,
            },
        ))
    }
}

/// Reads a file of at most [`MAX_FILE_BYTES`] (reading one byte past the limit at most, so a
/// file that grows while read is caught too).
pub(crate) fn read(path: &Path) -> Result<Vec<u8>, Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let too_large = |bytes: u64| Error::TooLarge {
        path: path.to_path_buf(),
        bytes,
        limit: MAX_FILE_BYTES,
    };
    let size = file.metadata().map_err(io)?.len();
    if size > MAX_FILE_BYTES as u64 {
        return Err(too_large(size));
    }
    let mut bytes = Vec::with_capacity(size as usize);
    file.take(MAX_FILE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() > MAX_FILE_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

fn check(dataset: Dataset, file: &str, bytes: &[u8], path: &Path) -> Checksum {
    let Some((_, expected)) = dataset.checksums().iter().find(|(name, _)| *name == file) else {
        return Checksum::Unknown;
    };
    let found: String = Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    if found == *expected {
        Checksum::Verified
    } else {
        eprintln!(
            "warning: {} differs from the known copy of {file} (SHA-256 {found}, expected {expected})",
            path.display()
        );
        Checksum::Mismatch {
            expected: expected.to_string(),
            found,
        }
    }
}

/// GET `url` (http or https, TLS by rustls with the ring provider and the webpki roots).
///
/// ring is chosen over rustls' default aws-lc-rs because it builds without cmake; rustls marks it
/// deprecated only for lacking post-quantum key exchange, which downloading public files does not
/// need.
#[allow(deprecated)]
fn download(url: &str) -> Result<Vec<u8>, String> {
    let tls = ureq::tls::TlsConfig::builder()
        .provider(ureq::tls::TlsProvider::Rustls)
        .root_certs(ureq::tls::RootCerts::WebPki)
        .unversioned_rustls_crypto_provider(Arc::new(rustls::crypto::ring::default_provider()))
        .build();
    let agent = ureq::Agent::config_builder()
        .tls_config(tls)
        .timeout_global(Some(Duration::from_secs(60)))
        .build()
        .new_agent();
    let mut response = agent.get(url).call().map_err(|e| e.to_string())?;
    response
        .body_mut()
        .with_config()
        .limit(MAX_FILE_BYTES as u64)
        .read_to_vec()
        .map_err(|e| e.to_string())
}
