//! Build script: links Embree 3 (Debian's `libembree-dev`, `libembree3.so`) when the
//! `embree` feature is enabled. Without the feature it does nothing, so the default
//! build needs no Embree installation.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_EMBREE").is_some() {
        println!("cargo:rustc-link-lib=embree3");
    }
}
