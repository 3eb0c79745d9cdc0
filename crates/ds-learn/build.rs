//! Links the system OpenBLAS (BLAS and LAPACK for Clarabel's PSD cones) when the `sdp` feature
//! is on; without it nothing is linked.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_SDP").is_some() {
        println!("cargo:rustc-link-lib=dylib=openblas");
    }
}
