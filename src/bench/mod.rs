//! `rt bench`: each ray kind of a scene generated once, traced by each engine, timed, reported.
//!
//! The ray kinds are those a render traces: primary rays (every pixel, in tiles of 4×2 packets),
//! shadow rays (from every primary hit toward every light, as the shader makes them) and
//! reflection rays (the mirror direction at every primary hit, whatever the material, so that
//! every scene has incoherent rays to measure). They are kept per tile, as the renderer's streams
//! are. Worker threads are pinned and take tiles from a shared counter; each measurement is
//! repeated and the engines alternate between repeats, so drift on a shared machine affects all
//! alike. Throughput is rays over wall-clock time of the whole set.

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

use crate::compile::{BvhQuality, CompileOptions, compile};
use crate::scene::{Limits, SceneErrors, parse_file};
use crate::simd::Isa;
use crate::trace::stream::{Engine, Packing};
use engine::run_once;
use report::best_median;
use std::io::Write as _;
use std::path::Path;
use std::time::Duration;

/// What to measure.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub threads: usize,
    pub repeats: usize,
    pub bvh: BvhQuality,
    /// Compile with object culling (see [`crate::compile::CompileOptions::object_culling`]).
    pub object_culling: bool,
    /// The ray–triangle test.
    pub intersection: crate::compile::Intersection,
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

fn run_desc(
    desc: &crate::scene::SceneDesc,
    label: &str,
    options: &BenchOptions,
) -> Result<Report, BenchError> {
    if options.embree && !cfg!(feature = "embree") {
        return Err(BenchError::NoEmbree);
    }
    // The bench measures trace speed beside Embree's medium-quality build: `auto` builds the
    // medium tree here, whatever the scene's image would pick.
    let bvh_quality = match options.bvh {
        BvhQuality::Auto => BvhQuality::Medium,
        preset => preset,
    };
    let scene = compile(
        desc,
        &CompileOptions {
            bvh_quality,
            object_culling: options.object_culling,
            settings: crate::compile::Settings { intersection: options.intersection, ..Default::default() },
            // Every engine is measured: the packet engine reads the wide tree.
            skip_wide_tree: false,
            threads: options.threads.max(1),
            expected_rays: None,
        },
    );
    let sets = ray_sets(&scene, 16);
    let mut dump = match &options.dump {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).map_err(|source| BenchError::Dump { path: p.clone(), source })?,
        )),
        None => None,
    };
    let threads = options.threads.max(1);
    #[allow(unused_mut)]
    let mut notes = Vec::new();
    #[allow(unused_mut)] // Set only with the `embree` feature.
    let mut embree_build = None;
    #[allow(unused_mut)] // Set only with the `embree` feature.
    let mut embree_medium_build = None;
    #[cfg(feature = "embree")]
    let embree_input = if options.embree { Some(embree::EmbreeInput::new(&scene, threads)?) } else { None };
    // The scene in the mode paired with rt's test (robust for watertight), and in the other one.
    #[cfg(feature = "embree")]
    let robust = options.intersection == crate::compile::Intersection::Watertight;
    #[cfg(feature = "embree")]
    let embree_scenes = match &embree_input {
        Some(input) => {
            let (s, build) = input.build(robust)?;
            let (other, other_build) = input.build(!robust)?;
            // The medium-quality build is timed only, beside rt's default build.
            let medium = input.build_with(robust, crate::embree::Quality::Medium)?.1;
            embree_build = Some(build);
            embree_medium_build = Some(medium);
            notes.push(format!(
                "{}; high-quality BVH built in {:.1} ms ({:.1} ms in the other mode, medium quality \
                 {:.1} ms); {} (embree-*), \
                 {} (embree-{}-*); rays traced on rt's pinned threads",
                input.device.description(),
                build.as_secs_f64() * 1e3,
                other_build.as_secs_f64() * 1e3,
                medium.as_secs_f64() * 1e3,
                if robust {
                    "RTC_SCENE_FLAG_ROBUST (watertight, as rt's default test)"
                } else {
                    "Embree's default, non-robust intersection (as rt's Möller–Trumbore mode)"
                },
                if robust { "Embree's default mode" } else { "RTC_SCENE_FLAG_ROBUST" },
                if robust { "default" } else { "robust" },
            ));
            Some((s, other))
        }
        None => None,
    };
    let rt_engine = |engine, packing| -> Box<dyn TileTracer + '_> {
        Box::new(RtTracer { scene: &scene, engine, packing, isa: None })
    };
    #[allow(unused_mut)] // Embree engines are added with the `embree` feature.
    let mut engines: Vec<(BenchEngine, Box<dyn TileTracer + '_>)> = vec![
        (BenchEngine::RtPacket(Packing::Group), rt_engine(Engine::Packet, Packing::Group)),
        (BenchEngine::RtPacket(Packing::Sorted), rt_engine(Engine::Packet, Packing::Sorted)),
        (BenchEngine::RtPacket(Packing::Plain), rt_engine(Engine::Packet, Packing::Plain)),
        (BenchEngine::RtPacket(Packing::Unpacked), rt_engine(Engine::Packet, Packing::Unpacked)),
        (BenchEngine::RtScalar, rt_engine(Engine::Scalar, Packing::Plain)),
    ];
    // The AVX-512 kernels beside the default ones, in the same run, where the CPU has them.
    if Isa::Avx512.available() && Isa::best() != Isa::Avx512 {
        let tracer = RtTracer {
            scene: &scene,
            engine: Engine::Packet,
            packing: Packing::Group,
            isa: Some(Isa::Avx512),
        };
        engines.push((BenchEngine::RtPacketAvx512, Box::new(tracer)));
    }
    #[cfg(feature = "embree")]
    if let Some((s, other)) = &embree_scenes {
        for e in [
            BenchEngine::Embree1,
            BenchEngine::Embree8 { coherent: false },
            BenchEngine::Embree8 { coherent: true },
            BenchEngine::Embree16 { coherent: false },
            BenchEngine::Embree16 { coherent: true },
        ] {
            engines.push((e, Box::new(embree::EmbreeTracer { scene: s, engine: e })));
        }
        for wide in [8, 16] {
            for coherent in [false, true] {
                let e = BenchEngine::EmbreeOther { wide, coherent, robust: !robust };
                engines.push((e, Box::new(embree::EmbreeTracer { scene: other, engine: e })));
            }
        }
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
        let rays = set.len();
        // Reference answers: Embree's single-ray path when measured, else rt's scalar oracle.
        let reference_engine =
            engines.iter().position(|(e, _)| *e == BenchEngine::Embree1).unwrap_or_else(|| {
                engines.iter().position(|(e, _)| *e == BenchEngine::RtScalar).expect("scalar engine")
            });
        let (_, reference) =
            run_once(engines[reference_engine].1.as_ref(), set, threads, true).map_err(BenchError::Spawn)?;
        let mut times: Vec<Vec<Duration>> = vec![Vec::new(); engines.len()];
        let mut agreement = vec![None; engines.len()];
        let mut strict = vec![None; engines.len()];
        for (i, (e, tracer)) in engines.iter().enumerate() {
            let (_, answers) = run_once(tracer.as_ref(), set, threads, true).map_err(BenchError::Spawn)?;
            let (mut agree, mut exact) = (0, 0);
            for (t, (ours, theirs)) in answers.iter().zip(&reference).enumerate() {
                for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
                    exact += a.agrees(b, 1e-4) as usize;
                    if a.agrees_up_to_ties(b, 1e-4, &scene) {
                        agree += 1;
                    } else if let Some(out) = dump.as_mut() {
                        let ray = &set.tiles[t][k];
                        let _ = writeln!(
                            out,
                            "{} {} ray {:?} {:?} t_min {} t_max {}: {a:?} vs reference {b:?}",
                            e.name(set.kind),
                            set.kind.name(),
                            ray.origin.to_array(),
                            ray.dir.to_array(),
                            ray.t_min,
                            ray.t_max
                        );
                    }
                }
            }
            agreement[i] = Some(agree as f64 / rays as f64);
            strict[i] = Some(exact as f64 / rays as f64);
        }
        for _ in 0..options.repeats {
            for (i, (_, tracer)) in engines.iter().enumerate() {
                times[i].push(run_once(tracer.as_ref(), set, threads, false).map_err(BenchError::Spawn)?.0);
            }
        }
        let mut measured: Vec<Measurement> = engines
            .iter()
            .zip(times)
            .zip(agreement)
            .zip(strict)
            .map(|((((e, _), t), agreement), strict_agreement)| {
                let (best, median) = best_median(rays, t);
                Measurement {
                    engine: e.name(set.kind),
                    kind: set.kind,
                    rays,
                    threads,
                    best,
                    median,
                    agreement,
                    strict_agreement,
                    embree8_ratio: None,
                    embree16_ratio: None,
                    other8_ratio: None,
                    other16_ratio: None,
                }
            })
            .collect();
        // `embree-8` is Embree's 8-wide path with the faster of its two context flags; likewise
        // `embree-16` and the other mode's `embree-default-8` (or `embree-robust-8`) and `-16`.
        let summaries: [(&str, &'static str, fn(&mut Measurement) -> &mut Option<f64>); 6] = [
            ("embree-8-", "embree-8", |m| &mut m.embree8_ratio),
            ("embree-16-", "embree-16", |m| &mut m.embree16_ratio),
            ("embree-default-8-", "embree-default-8", |m| &mut m.other8_ratio),
            ("embree-default-16-", "embree-default-16", |m| &mut m.other16_ratio),
            ("embree-robust-8-", "embree-robust-8", |m| &mut m.other8_ratio),
            ("embree-robust-16-", "embree-robust-16", |m| &mut m.other16_ratio),
        ];
        for (prefix, name, ratio) in summaries {
            let best = measured
                .iter()
                .filter(|m| m.engine.starts_with(prefix))
                .max_by(|a, b| a.best.total_cmp(&b.best))
                .cloned();
            if let Some(e) = best {
                for m in measured.iter_mut().filter(|m| m.engine.starts_with("rt-")) {
                    *ratio(m) = Some(m.best / e.best);
                }
                measured.push(Measurement { engine: name, ..e });
            }
        }
        lines.extend(measured);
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
