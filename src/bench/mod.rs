//! `rt bench`: each ray kind of a scene generated once, traced by each engine, timed, reported.
//!
//! The ray kinds are those a render traces: primary rays (every pixel, in tiles of 4×2 packets),
//! shadow rays (from every primary hit toward every light, as the shader makes them) and
//! reflection rays (the mirror direction at every primary hit, whatever the material, so that
//! every scene has incoherent rays to measure). They are kept per tile, as the renderer's streams
//! are. Worker threads are pinned and take tiles from a shared counter; each measurement is
//! repeated in rounds, every engine once per round, each round starting one engine later, so
//! drift on a shared machine affects all alike; by default the rounds go on for a few seconds
//! ([`engine::DEFAULT_ROUNDS`]). Throughput is rays over the time from every worker ready (its
//! thread started, its tracer made) to the last tile traced (`util::pool::run_pinned_timed`).

pub mod agreement;
#[cfg(feature = "embree")]
pub mod embree;
pub mod engine;
pub mod rays;
pub mod report;

pub use agreement::{Answer, share_edge};
pub use engine::{BenchEngine, RtTracer, TileTracer, Worker};
pub use rays::{Kind, RaySet, generated_mesh, ray_sets};
pub use report::{Measurement, Report};

use crate::compile::{BvhQuality, CompileOptions, CompiledScene, compile};
use crate::scene::{Limits, SceneErrors, parse_file};
use engine::{Engines, Rounds, rt_engines, time_engines};
use report::{add_embree_summaries, best_median};
use std::path::Path;

/// What to measure.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub threads: usize,
    /// How many timed rounds each ray kind gets ([`engine::DEFAULT_ROUNDS`] unless `--repeats`).
    pub rounds: Rounds,
    pub bvh: BvhQuality,
    /// Compile with object culling (see [`crate::compile::CompileOptions::object_culling`]).
    pub object_culling: bool,
    /// Which `model` lines are instanced ([`crate::compile::CompileOptions::instancing`]).
    pub instancing: crate::compile::Instancing,
    /// The ray–triangle test.
    pub intersection: crate::compile::Intersection,
    /// Also time every engine on one thread, alternating with `threads` in each round, and
    /// report the ratio ([`Measurement::one_thread`]); nothing more when `threads` is 1.
    pub scaling: bool,
    /// Also trace through Embree (only with the `embree` feature).
    pub embree: bool,
    /// Write every ray on which an engine disagrees with the reference to this file.
    pub dump: Option<std::path::PathBuf>,
    /// The memory budget in bytes (`--max-memory`; default
    /// [`crate::util::memory::default_budget`]).
    pub max_memory: Option<u64>,
}

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("{0}")]
    Scene(#[from] SceneErrors),
    #[error("--embree needs a build with `--features embree`")]
    NoEmbree,
    #[error("cannot write {path}: {source}")]
    Dump {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[cfg(feature = "embree")]
    #[error("embree: {0}")]
    Embree(#[from] crate::embree::EmbreeError),
    /// `--mesh` of more triangles than the memory budget holds, refused before generating.
    #[error(
        "--mesh {triangles}: the scene text and its render would need {}; the memory budget is {} \
         (see --max-memory)",
        crate::util::fs::human_bytes(*.bytes),
        crate::util::fs::human_bytes(*.limit)
    )]
    MeshTooLarge { triangles: usize, bytes: u128, limit: u64 },
    /// A worker thread could not be started.
    #[error("cannot start a benchmark thread: {0} (try fewer with --threads)")]
    Spawn(#[source] std::io::Error),
}

/// Runs the benchmark of one scene file.
pub fn run(path: &Path, options: &BenchOptions) -> Result<Report, BenchError> {
    let desc = parse_file(path, &limits(options))?;
    run_desc(&desc, &path.display().to_string(), options)
}

/// Runs the benchmark of a generated mesh of about `triangles` triangles ([`generated_mesh`]).
pub fn run_generated(triangles: usize, options: &BenchOptions) -> Result<Report, BenchError> {
    let limits = limits(options);
    // The text (about 3 vertex lines of 60 bytes and a tri line per triangle, at most) and every
    // triangle at its bytes from text to render, checked before anything is generated.
    let per_triangle = 256 + u128::from(crate::scene::BYTES_PER_PRIMITIVE);
    let bytes = triangles as u128 * per_triangle;
    if bytes > u128::from(limits.max_memory) {
        return Err(BenchError::MeshTooLarge { triangles, bytes, limit: limits.max_memory });
    }
    let label = format!("generated mesh of {triangles} triangles");
    let desc = crate::scene::parse_str(&generated_mesh(triangles), Path::new("generated.test"), &limits)?;
    run_desc(&desc, &label, options)
}

/// The scene limits under the run's memory budget.
fn limits(options: &BenchOptions) -> Limits {
    Limits::for_memory(options.max_memory.unwrap_or_else(crate::util::memory::default_budget))
}

/// Compiles the scene, makes its ray sets and engines, and measures every engine on every set.
fn run_desc(
    desc: &crate::scene::SceneDesc,
    label: &str,
    options: &BenchOptions,
) -> Result<Report, BenchError> {
    if options.embree && !cfg!(feature = "embree") {
        return Err(BenchError::NoEmbree);
    }
    let threads = options.threads.max(1);
    let scene = compile_for_bench(desc, options);
    // The render's tiles, so that each stream holds the rays a render's would.
    let sets = ray_sets(&scene, crate::render::tile_size(&scene, None));
    let mut dump = create_dump(options)?;
    #[allow(unused_mut)] // Embree's note is added with the `embree` feature.
    let mut notes = Vec::new();
    #[cfg(feature = "embree")]
    let embree_input = if options.embree { Some(embree::EmbreeInput::new(&scene, threads)?) } else { None };
    #[cfg(feature = "embree")]
    let embree_scenes = embree_input.as_ref().map(|input| input.scenes(options.intersection)).transpose()?;
    #[allow(unused_mut)] // Embree's engines are added with the `embree` feature.
    let mut engines = rt_engines(&scene);
    #[allow(unused_mut)] // Set only with the `embree` feature.
    let (mut embree_build, mut embree_medium_build) = (None, None);
    #[cfg(feature = "embree")]
    if let Some(e) = &embree_scenes {
        notes.push(e.note.clone());
        (embree_build, embree_medium_build) = (Some(e.build), Some(e.medium_build));
        engines.extend(e.engines());
    }
    let mut lines = Vec::new();
    for set in &sets {
        if set.is_empty() {
            notes.push(format!(
                "no {} rays (the scene has {})",
                set.kind.name(),
                if set.kind == Kind::Shadow { "no lights" } else { "no hits" }
            ));
            continue;
        }
        let dump = dump.as_mut().map(|d| d as &mut dyn std::io::Write);
        lines.extend(measure(&engines, set, &scene, threads, options.scaling, options.rounds, dump)?);
    }
    Ok(Report {
        scene: label.to_string(),
        triangles: scene.triangle_count(),
        spheres: scene.sphere_count(),
        objects: desc.objects.len(),
        object_culling: scene.object_culling,
        threads,
        bvh: scene.bvh_quality,
        bvh_build: scene.bvh_build_time,
        embree_build,
        embree_medium_build,
        bytes_per_primitive: scene.trace_bytes() as f64 / scene.primitive_count().max(1) as f64,
        notes,
        lines,
    })
}

/// The scene as the bench measures it: with every engine's tree, and the medium-quality BVH
/// for `--bvh auto`.
fn compile_for_bench(desc: &crate::scene::SceneDesc, options: &BenchOptions) -> CompiledScene {
    // The bench measures trace speed beside Embree's medium-quality build: `auto` builds the
    // medium tree here, whatever the scene's image would pick.
    let bvh_quality = match options.bvh {
        BvhQuality::Auto => BvhQuality::Medium,
        preset => preset,
    };
    compile(
        desc,
        &CompileOptions {
            bvh_quality,
            object_culling: options.object_culling,
            settings: crate::compile::Settings { intersection: options.intersection, ..Default::default() },
            // Every engine is measured: the packet engine reads the wide tree.
            skip_wide_tree: false,
            threads: options.threads.max(1),
            expected_rays: None,
            instancing: options.instancing,
        },
    )
}

/// The `--dump` file, created (and truncated) before anything is measured.
fn create_dump(options: &BenchOptions) -> Result<Option<std::io::BufWriter<std::fs::File>>, BenchError> {
    let Some(path) = &options.dump else { return Ok(None) };
    let file =
        std::fs::File::create(path).map_err(|source| BenchError::Dump { path: path.clone(), source })?;
    Ok(Some(std::io::BufWriter::new(file)))
}

/// One report line per engine on one ray set: agreement with the reference first (on `threads`),
/// then the timed rounds (on `threads`, and with `scaling` on one thread too), then the Embree
/// summary lines and rt's ratios against them.
fn measure(
    engines: &Engines<'_>,
    set: &RaySet,
    scene: &CompiledScene,
    threads: usize,
    scaling: bool,
    rounds: Rounds,
    dump: Option<&mut dyn std::io::Write>,
) -> Result<Vec<Measurement>, BenchError> {
    let rays = set.len();
    let agreement =
        agreement::against_reference(engines, set, scene, threads, dump).map_err(BenchError::Spawn)?;
    // The times of each engine by thread count: `threads`, then one when scaling.
    let thread_counts: &[usize] = if scaling && threads > 1 { &[threads, 1] } else { &[threads] };
    let times = time_engines(engines, set, thread_counts, rounds).map_err(BenchError::Spawn)?;
    let mut measured: Vec<Measurement> = engines
        .iter()
        .zip(times)
        .zip(agreement)
        .map(|(((e, _), mut t), (agreement, strict_agreement))| {
            let one_thread = t.get_mut(1).map(|one| best_median(rays, std::mem::take(one)));
            let rounds = t[0].len();
            let (best, median) = best_median(rays, std::mem::take(&mut t[0]));
            Measurement {
                engine: e.name(set.kind),
                kind: set.kind,
                rays,
                threads,
                best,
                median,
                rounds,
                one_thread,
                agreement: Some(agreement),
                strict_agreement: Some(strict_agreement),
                embree8_ratio: None,
                embree16_ratio: None,
                other8_ratio: None,
                other16_ratio: None,
            }
        })
        .collect();
    add_embree_summaries(&mut measured);
    Ok(measured)
}
