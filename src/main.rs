//! The `rt` binary: arguments in, errors out. All work is in the library.

mod cli;

use anyhow::Result;
use clap::{CommandFactory, Parser};
use cli::{Cli, Command};
use rt::image_io::ImageIoError;
use rt::render::{RenderError, RenderOptions, render_file};
use rt::scene::SceneErrors;
use std::io::{IsTerminal, Write};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// Set by Ctrl-C (SIGINT), SIGTERM or SIGHUP; the render stops at the next tile.
static CANCEL: AtomicBool = AtomicBool::new(false);

/// The signal that set [`CANCEL`]; a render it stopped exits with 128 + its number, as shells
/// report a process the signal ended (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// Exit status when standard output or standard error cannot be written (a closed pipe, a full
/// device): EX_IOERR of sysexits.h. Whatever image the command wrote is complete and kept.
const EXIT_OUTPUT: u8 = 74;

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
    rt::util::memory::configure_allocator();
    if let Err(message) = check_cpu() {
        let _ = writeln!(std::io::stderr(), "rt: {message}");
        return ExitCode::FAILURE;
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return clap_exit(&e),
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.chain().any(|c| matches!(c.downcast_ref(), Some(RenderError::Cancelled(_)))) => {
            report(&e);
            let signal = SIGNAL.load(Ordering::SeqCst);
            ExitCode::from(u8::try_from(128 + signal).unwrap_or(130))
        }
        Err(e) if e.chain().any(|c| c.downcast_ref::<OutputFailed>().is_some()) => {
            report(&e);
            ExitCode::from(EXIT_OUTPUT)
        }
        Err(e) => {
            report(&e);
            if is_bad_input(&e) { ExitCode::from(EXIT_BAD_INPUT) } else { ExitCode::FAILURE }
        }
    }
}

/// Prints clap's help, version or usage error where clap would, with the status clap uses, or
/// [`EXIT_OUTPUT`] when that stream cannot be written.
fn clap_exit(e: &clap::Error) -> ExitCode {
    let text = e.render().to_string();
    let written = if e.use_stderr() {
        std::io::stderr().lock().write_all(text.as_bytes())
    } else {
        let mut out = std::io::stdout().lock();
        out.write_all(text.as_bytes()).and_then(|()| out.flush())
    };
    match written {
        Ok(()) => ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(EXIT_BAD_INPUT)),
        Err(_) => ExitCode::from(EXIT_OUTPUT),
    }
}

/// Standard output could not be written; what the command wrote to files is complete.
#[derive(Debug, thiserror::Error)]
#[error("cannot write to standard output: {0}")]
struct OutputFailed(std::io::Error);

/// Writes `text` to standard output and flushes it, as an error instead of a panic when stdout is
/// a closed pipe or a full device.
fn print_out(text: &str) -> Result<(), OutputFailed> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes()).and_then(|()| out.flush()).map_err(OutputFailed)
}

/// Some of several scenes failed (each was reported as it failed).
#[derive(Debug, thiserror::Error)]
#[error("{failed} of {total} scenes failed")]
struct ScenesFailed {
    failed: usize,
    total: usize,
    /// Every failure was bad input (exit status 2, else 1).
    bad_input: bool,
}

/// `rt diff` found the images further apart than a gate allows (exit status 1).
#[derive(Debug, thiserror::Error)]
#[error("{0} of the diff's limits exceeded")]
struct GatesFailed(usize);

/// Prints an error on stderr: scene errors one per line as `file:line: command: message` (the
/// form editors jump to), anything else as one `rt: ` line with its causes.
/// A standard error that cannot be written (closed, full) is ignored: the exit status still tells.
fn report(e: &anyhow::Error) {
    let mut err = std::io::stderr().lock();
    if let Some(SceneErrors::Parse(errors)) = e.chain().find_map(|c| c.downcast_ref()) {
        for error in errors {
            if writeln!(err, "{}", escape_controls(&error.to_string())).is_err() {
                return;
            }
        }
        let file = errors.first().map(|e| e.span.file.display().to_string());
        let count: u64 = errors
            .iter()
            .map(|e| match e.kind {
                rt::scene::SceneErrorKind::More(n) => n,
                _ => 1,
            })
            .sum();
        let _ = writeln!(
            err,
            "rt: {count} error{} in {}; no image written",
            if count == 1 { "" } else { "s" },
            file.unwrap_or_default()
        );
        return;
    }
    let _ = writeln!(err, "rt: {}", escape_controls(&message(e)));
}

/// Control characters of a message (a path or name from a scene, say) escaped, so that nothing
/// rt prints can act on a terminal.
fn escape_controls(text: &str) -> String {
    text.split('\n').map(rt::scene::echo_controls).collect::<Vec<_>>().join("\n")
}

/// The error and its causes joined by `: `, leaving out a cause whose text the message already
/// holds (our errors name their source in their own message).
fn message(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

/// Bad input (the scene, its output name, the arguments) exits with status 2, like clap's usage
/// errors; anything else (a failed write, say) with 1.
fn is_bad_input(e: &anyhow::Error) -> bool {
    // `RenderError` wraps these as its source, so they show up in the chain.
    e.chain().any(|c| {
        c.downcast_ref::<SceneErrors>().is_some()
            || c.downcast_ref::<ScenesFailed>().is_some_and(|f| f.bad_input)
            // `rt diff`: unreadable images, different sizes, a heatmap it cannot write (status 1
            // is for images that fail a limit).
            || c.downcast_ref::<rt::compare::DiffError>().is_some()
            || matches!(
                c.downcast_ref::<ImageIoError>(),
                Some(
                    ImageIoError::UnsupportedFormat { .. }
                        | ImageIoError::PartialNotPng { .. }
                        | ImageIoError::BadPartial { .. }
                )
            )
            || matches!(
                c.downcast_ref::<RenderError>(),
                Some(
                    RenderError::Part { .. }
                        | RenderError::TooManySamples { .. }
                        | RenderError::Camera { .. }
                        | RenderError::Resolution { .. }
                        | RenderError::OutputPlace { .. }
                        | RenderError::OverStats { .. }
                        | RenderError::TooManyRays { .. }
                )
            )
            || c.downcast_ref::<rt::util::fs::OverInput>().is_some()
            || matches!(
                c.downcast_ref::<rt::bench::BenchError>(),
                Some(rt::bench::BenchError::MeshTooLarge { .. } | rt::bench::BenchError::NoEmbree)
            )
            || matches!(
                c.downcast_ref::<rt::merge::MergeError>(),
                Some(rt::merge::MergeError::Mismatch { .. } | rt::merge::MergeError::Overlap { .. })
                    | Some(rt::merge::MergeError::Gap { .. } | rt::merge::MergeError::FloatOutput(_))
            )
    })
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Some(Command::Completions { shell }) => print_completions(shell),
        Some(Command::Man) => print_man_page(),
        Some(Command::Diff(args)) => diff(&args),
        Some(Command::Merge(args)) => merge(&args),
        Some(Command::Bench(args)) => bench(&args),
        None => render_scenes(&cli.render),
    }
}

/// `rt completions SHELL`: the completion script clap generates from the definition.
fn print_completions(shell: clap_complete::Shell) -> Result<()> {
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut Cli::command(), "rt", &mut script);
    Ok(print_out(&String::from_utf8_lossy(&script))?)
}

/// `rt man`: the man page clap generates from the definition.
fn print_man_page() -> Result<()> {
    let mut page = Vec::new();
    clap_mangen::Man::new(Cli::command()).render(&mut page)?;
    Ok(print_out(&String::from_utf8_lossy(&page))?)
}

/// `rt diff A B`: the measures, then the gates asked for; an error when any gate fails.
fn diff(args: &cli::DiffArgs) -> Result<()> {
    use rt::compare::Gate;
    let budget = args.max_memory.unwrap_or_else(rt::util::memory::default_budget);
    let d = rt::compare::diff_files(&args.a, &args.b, args.threshold, args.heatmap.as_deref(), budget)?;
    let gates: Vec<Gate> = args
        .max_rmse
        .map(Gate::MaxRmse)
        .into_iter()
        .chain(
            args.max_share_over.iter().map(|&(threshold, percent)| Gate::MaxShareOver { threshold, percent }),
        )
        .chain(args.min_psnr.map(Gate::MinPsnr))
        .collect();
    let results = d.check(&gates);
    if args.json {
        print_out(&d.json(&results))?;
    } else {
        let mut text = format!("{d}\n");
        for r in &results {
            text.push_str(&format!("{r}\n"));
        }
        print_out(&text)?;
    }
    if results.iter().all(|r| r.pass) {
        Ok(())
    } else {
        Err(GatesFailed(results.iter().filter(|r| !r.pass).count()).into())
    }
}

/// `rt merge -o FILE PARTS...`.
fn merge(args: &cli::MergeArgs) -> Result<()> {
    let merged = rt::merge::merge(&args.parts, &args.output)?;
    Ok(print_out(&format!(
        "{}: {}x{}, merged from {} parts\n",
        args.output.display(),
        merged.width,
        merged.height,
        merged.parts
    ))?)
}

/// `rt bench`: a scene file or a generated mesh, as a table or JSON lines.
fn bench(args: &cli::BenchArgs) -> Result<()> {
    let options = rt::bench::BenchOptions::from(args);
    let report = match (&args.scene, args.mesh) {
        (_, Some(triangles)) => rt::bench::run_generated(triangles, &options)?,
        (Some(scene), None) => rt::bench::run(scene, &options)?,
        (None, None) => unreachable!("clap requires a scene or --mesh"),
    };
    Ok(print_out(&if args.json { report.json() } else { report.table() })?)
}

/// Exits with clap's usage error (status 2) for argument combinations clap cannot express.
fn check_render_usage(args: &cli::RenderArgs) {
    if args.scenes.is_empty() {
        Cli::command().error(clap::error::ErrorKind::MissingRequiredArgument, "no scene file given").exit();
    }
    if args.scenes.len() > 1 && args.output.is_some() {
        Cli::command()
            .error(
                clap::error::ErrorKind::ArgumentConflict,
                "-o names one image; with several scenes each goes to its own `output`",
            )
            .exit();
    }
}

/// A bar on standard error only when a person is watching it.
fn progress_bar(quiet: bool) -> Option<indicatif::ProgressBar> {
    (!quiet && std::io::stderr().is_terminal()).then(|| {
        let bar =
            indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr_with_hz(10));
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} tiles, {eta} left",
        ) {
            bar.set_style(style);
        }
        bar
    })
}

/// `rt SCENE...`: each scene in turn with its summary line; a scene that fails is reported and
/// the next one rendered (an interrupt stops them all); then `--stats-json`.
fn render_scenes(args: &cli::RenderArgs) -> Result<()> {
    stop_render_on_signals();
    check_render_usage(args);
    let options = RenderOptions::from(args);
    let bar = progress_bar(args.quiet);
    let progress = |done: usize, all: usize| {
        if let Some(bar) = &bar {
            bar.set_length(all as u64);
            bar.set_position(done as u64);
        }
    };
    let progress: Option<&(dyn Fn(usize, usize) + Sync)> = if bar.is_some() { Some(&progress) } else { None };
    // `--stats-json -` takes standard output for the JSON alone.
    let json_to_stdout = args.stats_json.as_deref() == Some(std::path::Path::new("-"));
    // Never the JSON over a scene (nor an image over it: render_file checks that).
    let over_a_scene = |p: &&std::path::Path| args.scenes.iter().any(|s| rt::util::fs::same_file(p, s));
    if let Some(path) = args.stats_json.as_deref().filter(over_a_scene) {
        return Err(rt::util::fs::OverInput { path: path.to_path_buf(), input: "a scene file" }.into());
    }
    // Its folder is checked now, as an image's is, so that no image is written by a run that
    // cannot write its figures.
    if let Some(path) = args.stats_json.as_deref().filter(|_| !json_to_stdout) {
        rt::render::check_file_place(path, "name a file for --stats-json")?;
    }
    let mut all = Vec::new();
    let mut failed: Vec<anyhow::Error> = Vec::new();
    for scene in &args.scenes {
        let result = render_file(scene, args.output.as_deref(), &options, progress, Some(&CANCEL));
        if let Some(bar) = &bar {
            bar.reset();
        }
        let summaries = match result {
            Ok(s) => s,
            Err(e @ RenderError::Cancelled(_)) => return Err(e.into()),
            Err(e) if args.scenes.len() == 1 => return Err(e.into()),
            Err(e) => {
                let e = anyhow::Error::from(e);
                report(&e);
                failed.push(e);
                continue;
            }
        };
        for warning in summaries.iter().filter_map(|s| s.warning()) {
            let _ = writeln!(std::io::stderr(), "rt: warning: {warning}");
        }
        if !args.quiet && !json_to_stdout {
            for summary in &summaries {
                print_out(&format!("{summary}\n"))?;
            }
        }
        all.extend(summaries);
    }
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    if let Some(path) = &args.stats_json {
        write_stats_json(path, json_to_stdout, &all)?;
    }
    if !failed.is_empty() {
        let bad_input = failed.iter().all(is_bad_input);
        return Err(ScenesFailed { failed: failed.len(), total: args.scenes.len(), bad_input }.into());
    }
    Ok(())
}

/// `--stats-json`: one object per image, to standard output or through a temporary into `path`,
/// never over an image of this run.
fn write_stats_json(
    path: &std::path::Path,
    to_stdout: bool,
    summaries: &[rt::render::Summary],
) -> Result<()> {
    if let Some(s) = summaries.iter().find(|s| rt::util::fs::same_file(path, &s.output)) {
        let input = "an image this command wrote";
        return Err(rt::util::fs::OverInput { path: s.output.clone(), input }.into());
    }
    let json: String = summaries.iter().map(|s| s.json()).collect();
    if to_stdout { Ok(print_out(&json)?) } else { write_text(path, &json) }
}

/// Writes a small text file through a temporary and a rename, like the images.
fn write_text(path: &std::path::Path, text: &str) -> Result<()> {
    rt::util::fs::write_atomically(path, |w| w.write_all(text.as_bytes()), |e| e)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

/// Ctrl-C (SIGINT), SIGTERM (`timeout`, Slurm, `kill`) and SIGHUP (a closed terminal) alike:
/// the first stops the render at the next tile, keeps the old image and leaves no temporary; a
/// second ends rt at once (a temporary it leaves then is removed by the next run that writes
/// the same image). Other commands keep the default: a signal ends them at once.
fn stop_render_on_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return;
    };
    // Without the thread (the system would not start one), signals keep their default action.
    let _ = std::thread::Builder::new().name("rt-signals".to_string()).spawn(move || {
        for signal in signals.forever() {
            if CANCEL.load(Ordering::SeqCst) {
                std::process::exit(128 + signal);
            }
            SIGNAL.store(signal, Ordering::SeqCst);
            CANCEL.store(true, Ordering::SeqCst);
        }
    });
}
