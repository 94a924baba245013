//! Build script: links Embree 3 (Debian's `libembree-dev`, `libembree3.so`) when the
//! `embree` feature is enabled (without it the default build needs no Embree installation), and
//! records what `rt --version` and `--stats-json` report about the build: the git commit
//! (`RT_GIT_COMMIT`, "unknown" outside a git checkout), the cargo features (`RT_FEATURES`) and the
//! vector instruction sets compiled in (`RT_TARGET_ISA`).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    let text = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (out.status.success() && !text.is_empty()).then_some(text)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_EMBREE").is_some() {
        println!("cargo:rustc-link-lib=embree3");
    }

    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=RT_GIT_COMMIT={commit}");
    // A new commit moves HEAD (detached) or the branch it names; rebuild the string then.
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        println!("cargo:rerun-if-changed={dir}/HEAD");
    }
    if let (Some(common), Some(branch)) =
        (git(&["rev-parse", "--git-common-dir"]), git(&["symbolic-ref", "-q", "HEAD"]))
    {
        println!("cargo:rerun-if-changed={common}/{branch}");
        println!("cargo:rerun-if-changed={common}/packed-refs");
    }

    let mut features: Vec<String> = std::env::vars()
        .filter_map(|(k, _)| k.strip_prefix("CARGO_FEATURE_").map(|f| f.to_lowercase().replace('_', "-")))
        .filter(|f| f != "default")
        .collect();
    features.sort();
    let features = if features.is_empty() { "none".to_string() } else { features.join(",") };
    println!("cargo:rustc-env=RT_FEATURES={features}");

    let target = std::env::var("CARGO_CFG_TARGET_FEATURE").unwrap_or_default();
    let isa: Vec<&str> = ["sse4.2", "avx", "avx2", "fma", "avx512f", "avx512vl"]
        .into_iter()
        .filter(|f| target.split(',').any(|t| t == *f))
        .collect();
    println!("cargo:rustc-env=RT_TARGET_ISA={}", isa.join(","));
}
