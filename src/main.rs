//! The `rt` binary: arguments in, errors out. All work is in the library.

mod cli;

use anyhow::Result;
use clap::Parser;
use cli::{Cli, Command};
use rt::render::{RenderError, RenderOptions, render_file};
use std::process::ExitCode;

/// Exit status for bad input (scene errors, bad arguments), as clap uses.
const EXIT_BAD_INPUT: u8 = 2;

/// Says so clearly, before any vector code runs, when the CPU lacks what the build needs.
#[inline(never)]
fn check_cpu() -> Result<(), String> {
    #[cfg(target_arch = "x86_64")]
    {
        let mut missing = Vec::new();
        if cfg!(target_feature = "avx2") && !std::is_x86_feature_detected!("avx2") {
            missing.push("AVX2");
        }
        if cfg!(target_feature = "fma") && !std::is_x86_feature_detected!("fma") {
            missing.push("FMA");
        }
        if !missing.is_empty() {
            return Err(format!(
                "this rt was built for x86-64-v3 but the CPU lacks {}; rebuild with \
                 RUSTFLAGS=\"-C target-cpu=native\" cargo build --release",
                missing.join(" and ")
            ));
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    if let Err(message) = check_cpu() {
        eprintln!("rt: {message}");
        return ExitCode::FAILURE;
    }
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rt: {e:#}");
            let bad_input = matches!(e.downcast_ref::<RenderError>(), Some(RenderError::Scene(_)))
                || e.downcast_ref::<rt::scene::SceneErrors>().is_some();
            if bad_input {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Some(Command::Bench(args)) => {
            let options = rt::bench::BenchOptions {
                threads: args.trace.threads.unwrap_or_else(default_threads),
                repeats: args.repeats.max(1),
                bvh: args.trace.bvh,
                embree: args.embree,
            };
            let report = rt::bench::run(&args.scene, &options)?;
            if args.json {
                print!("{}", report.json())
            } else {
                print!("{}", report.table())
            }
            Ok(())
        }
        None => {
            let args = cli.render;
            let Some(scene) = args.scene else {
                anyhow::bail!("no scene file given (try `rt --help`)");
            };
            let options = RenderOptions {
                threads: args.trace.threads.unwrap_or_else(default_threads),
                engine: args.engine,
                sort: !args.no_sort,
                compile: rt::compile::CompileOptions {
                    bvh_quality: args.trace.bvh,
                },
                ..RenderOptions::default()
            };
            let summary = render_file(&scene, args.output.as_deref(), &options, None, None)?;
            if !args.quiet {
                println!("{summary}");
            }
            Ok(())
        }
    }
}

fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
