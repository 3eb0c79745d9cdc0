//! Links the system OpenBLAS when it is installed, for Clarabel's PSD cones.
//!
//! safety-qp itself uses only Clarabel's second-order cones. But ds-learn's `sdp` feature turns
//! on Clarabel's PSD cones (which call BLAS/LAPACK), and cargo builds one Clarabel per build: in
//! a workspace build with `--all-features`, every binary that links Clarabel then needs OpenBLAS,
//! not only those that link ds-learn (whose build script links it). Every such binary links
//! safety-qp, so this script links OpenBLAS where it finds one (`OPENBLAS_LIB_DIR`, else the usual
//! system folders). The linker's `--as-needed` (rustc's default on Linux) drops it from binaries
//! that never call it; without OpenBLAS nothing is linked and nothing changes, and a warning says
//! how to pick up an OpenBLAS installed later.

use std::path::PathBuf;

const FOLDERS: [&str; 7] = [
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/opt/homebrew/opt/openblas/lib",
    "/usr/local/opt/openblas/lib",
];

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=OPENBLAS_LIB_DIR");
    let candidates = std::env::var_os("OPENBLAS_LIB_DIR")
        .map(PathBuf::from)
        .into_iter()
        .chain(FOLDERS.iter().map(PathBuf::from));
    for dir in candidates {
        let found = ["libopenblas.so", "libopenblas.dylib", "libopenblas.a"]
            .iter()
            .any(|name| dir.join(name).exists());
        if found {
            println!("cargo:rustc-link-search=native={}", dir.display());
            println!("cargo:rustc-link-lib=dylib=openblas");
            return;
        }
    }
    // Not found. Nothing is linked, which is right unless the build enables ds-learn's `sdp`
    // feature (e.g. `--all-features`); then the link fails later. Cargo keeps this script's
    // result until build.rs or OPENBLAS_LIB_DIR changes, so installing OpenBLAS afterwards needs
    // a rerun: say so once, now.
    println!(
        "cargo:warning=OpenBLAS not found (OPENBLAS_LIB_DIR or the usual system folders): fine \
         unless ds-learn's `sdp` feature is on (--all-features), whose binaries will then fail to \
         link. Install it (e.g. libopenblas-dev), then run `cargo clean -p safety-qp`."
    );
}
