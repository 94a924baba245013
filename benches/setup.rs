//! Setup of big scenes, stage by stage: parse throughput (MB/s of scene text) on 1 and on
//! `RT_THREADS` (default 2) threads, and the compile (BVH build included) of the parsed scene.
//! Each figure is the best of `RT_REPEATS` (default 5) runs, the two thread counts alternating.
//!
//! `cargo bench --bench setup -- SCENE...` (scenes from `make-big-scenes`, or scene7).
//!
//! With `--presets`, the build preset curve instead: for each obvhs preset, the BVH build on
//! `RT_THREADS` threads and the render of the scene's image at `RT_SPP` samples per pixel
//! (default 1) on the same threads (best of `RT_REPEATS` each, wall and CPU time), and the preset
//! `--bvh auto` picks from the image's ray bound.

use rt::compile::{BvhQuality, CompileOptions, compile, expected_rays};
use rt::render::{RenderOptions, render};
use rt::scene::{Limits, SceneDesc, parse_str_with};
use rt::util::rss::cpu_time;
use std::path::Path;
use std::time::{Duration, Instant};

fn main() {
    let env =
        |name: &str, default: usize| std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default);
    let threads = env("RT_THREADS", 2);
    let repeats = env("RT_REPEATS", 5).max(1);
    let scenes: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let presets = std::env::args().any(|a| a == "--presets");
    for scene in &scenes {
        if presets {
            preset_curve(scene, threads, repeats, env("RT_SPP", 1).max(1) as u32);
            continue;
        }
        let path = Path::new(scene);
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{scene}: {e}"));
        let text = String::from_utf8_lossy(&bytes);
        let mb = text.len() as f64 / 1e6;
        let mut best = [Duration::MAX; 2];
        let mut desc = None;
        for _ in 0..repeats {
            for (k, t) in [1, threads].into_iter().enumerate() {
                let start = Instant::now();
                let d = parse_str_with(&text, path, &Limits::default(), t).unwrap_or_else(|e| panic!("{e}"));
                best[k] = best[k].min(start.elapsed());
                desc = Some(d);
            }
        }
        let desc = desc.expect("parsed at least once");
        let start = Instant::now();
        let compiled = compile(&desc, &CompileOptions::default());
        let compile_time = start.elapsed();
        println!(
            "{scene}: {mb:.1} MB, {} triangles; parse 1 thread {:.3} s ({:.0} MB/s), {threads} threads {:.3} s \
             ({:.0} MB/s, {:.2}x); compile {:.3} s (BVH {:.3} s)",
            compiled.triangle_count(),
            best[0].as_secs_f64(),
            mb / best[0].as_secs_f64(),
            best[1].as_secs_f64(),
            mb / best[1].as_secs_f64(),
            best[0].as_secs_f64() / best[1].as_secs_f64(),
            compile_time.as_secs_f64(),
            compiled.bvh_build_time.as_secs_f64(),
        );
    }
}

/// The curve of one scene: build time against trace speed for every preset, and where `auto`
/// lands for the scene's own image.
fn preset_curve(scene: &str, threads: usize, repeats: usize, spp: u32) {
    let path = Path::new(scene);
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{scene}: {e}"));
    let desc: SceneDesc =
        parse_str_with(&text, path, &Limits::default(), threads).unwrap_or_else(|e| panic!("{e}"));
    drop(text);
    let primitives = desc.primitive_count();
    let settings = rt::compile::Settings { spp, ..Default::default() };
    let bound = expected_rays(&desc, &settings, u64::from(desc.width) * u64::from(desc.height));
    let auto = BvhQuality::for_work(bound, primitives);
    println!(
        "{scene}: {primitives} primitives, {}x{} at {spp} spp, ray bound {bound} ({:.1} per primitive): auto picks {auto:?}",
        desc.width,
        desc.height,
        bound as f64 / primitives as f64
    );
    use BvhQuality::*;
    for preset in [Fastest, VeryFast, Fast, Medium, Slow, VerySlow] {
        let options = CompileOptions { bvh_quality: preset, threads, settings, ..CompileOptions::default() };
        // Wall time, and the CPU time of the process (all threads), which load inflates less.
        let (mut build, mut trace, mut rays) = ([Duration::MAX; 2], [Duration::MAX; 2], 0);
        for _ in 0..repeats {
            let cpu = cpu_time();
            let compiled = compile(&desc, &options);
            build[1] = build[1].min(cpu_time() - cpu);
            build[0] = build[0].min(compiled.bvh_build_time);
            let render_options = RenderOptions { threads, compile: options, ..RenderOptions::default() };
            let cpu = cpu_time();
            let rendered = render(&compiled, &render_options, None, None).expect("the render runs");
            trace[1] = trace[1].min(cpu_time() - cpu);
            trace[0] = trace[0].min(rendered.time);
            rays = rendered.counts.total();
        }
        let mrays = |t: Duration| rays as f64 / t.as_secs_f64() / 1e6;
        println!(
            "  {preset:?}: BVH {:.3} s (compile {:.3} CPU s), render {:.3} s ({:.3} CPU s), {rays} rays, \
             {:.2} Mrays/s ({:.2} per CPU s)",
            build[0].as_secs_f64(),
            build[1].as_secs_f64(),
            trace[0].as_secs_f64(),
            trace[1].as_secs_f64(),
            mrays(trace[0]),
            mrays(trace[1]),
        );
    }
}
