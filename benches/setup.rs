//! Setup of big scenes, stage by stage: parse throughput (MB/s of scene text) on 1 and on
//! `RT_THREADS` (default 2) threads, and the compile (BVH build included) of the parsed scene.
//! Each figure is the best of `RT_REPEATS` (default 5) runs, the two thread counts alternating.
//!
//! `cargo bench --bench setup -- SCENE...` (scenes from `make-big-scenes`, or scene7).

use rt::compile::{CompileOptions, compile};
use rt::scene::{Limits, parse_str_with};
use std::path::Path;
use std::time::{Duration, Instant};

fn main() {
    let env =
        |name: &str, default: usize| std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default);
    let threads = env("RT_THREADS", 2);
    let repeats = env("RT_REPEATS", 5).max(1);
    let scenes: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    for scene in &scenes {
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
