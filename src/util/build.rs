//! What this rt is: version, git commit, cargo features, the instruction sets it was compiled for
//! and those the CPU it runs on has, and the CPU's model; for `rt --version` and `--stats-json`,
//! so that a figure can be traced to the build and machine that produced it.

/// The crate version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git commit the build was made from (12 hex digits), or `unknown` outside a git checkout.
pub const COMMIT: &str = env!("RT_GIT_COMMIT");

/// `rt --version`'s text after the name: version, commit, features, compiled-in ISA and the
/// second instruction set the packet kernels are compiled for ([`crate::simd::Isa`]).
pub const LONG_VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("RT_GIT_COMMIT"),
    "; features: ",
    env!("RT_FEATURES"),
    "; compiled for: ",
    env!("RT_TARGET_ISA"),
    "; packet kernels also compiled for avx512, run with RT_ISA=avx512 where the CPU has it",
    ")"
);

/// The cargo features built in (`embree`), sorted.
pub fn features() -> Vec<&'static str> {
    env!("RT_FEATURES").split(',').filter(|f| !f.is_empty() && *f != "none").collect()
}

/// The vector instruction sets the build may use everywhere (its target features).
pub fn compiled_isa() -> Vec<&'static str> {
    env!("RT_TARGET_ISA").split(',').filter(|f| !f.is_empty()).collect()
}

/// The vector instruction sets of the CPU running rt, of those that matter to its kernels.
pub fn cpu_isa() -> Vec<&'static str> {
    #[allow(unused_mut)]
    let mut found = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        for (name, present) in [
            ("sse4.2", has!("sse4.2")),
            ("avx", has!("avx")),
            ("avx2", has!("avx2")),
            ("fma", has!("fma")),
            ("avx512f", has!("avx512f")),
            ("avx512vl", has!("avx512vl")),
        ] {
            if present {
                found.push(name);
            }
        }
    }
    found
}

/// The CPU's model name (`/proc/cpuinfo` on Linux), if known.
pub fn cpu_model() -> Option<String> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    info.lines().find_map(|l| {
        l.strip_prefix("model name").and_then(|r| r.split_once(':')).map(|(_, v)| v.trim().to_string())
    })
}
