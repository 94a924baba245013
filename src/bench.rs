//! `rt bench`: each ray kind of a scene generated once, traced by each engine, timed, reported.
//!
//! The ray kinds are those a render traces: primary rays (every pixel, in tiles of 4×2 packets),
//! shadow rays (from every primary hit toward every light, as the shader makes them) and
//! reflection rays (the mirror direction at every primary hit, whatever the material, so that
//! every scene has incoherent rays to measure). They are kept per tile, as the renderer's streams
//! are. Worker threads are pinned and take tiles from a shared counter; each measurement is
//! repeated and the engines alternate between repeats, so drift on a shared machine affects all
//! alike. Throughput is rays over wall-clock time of the whole set.

use crate::compile::camera::primary_rays;
use crate::compile::{BvhQuality, CompileOptions, CompiledScene, compile};
use crate::scene::{Limits, SceneErrors, parse_file};
use crate::shade::{Surface, light};
use crate::trace::stream::{Engine, Packing, Packings, Tracer};
use crate::trace::{Hit, Ray, scalar};
use crate::util::rect::tiles;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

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
}

/// A ray kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Primary,
    Shadow,
    Reflection,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Primary => "primary",
            Kind::Shadow => "shadow",
            Kind::Reflection => "reflection",
        }
    }

    /// Shadow rays ask for any hit; the others for the closest.
    fn any_hit(self) -> bool {
        self == Kind::Shadow
    }
}

/// The rays of one kind, per tile.
pub struct RaySet {
    pub kind: Kind,
    pub tiles: Vec<Vec<Ray>>,
}

impl RaySet {
    pub fn len(&self) -> usize {
        self.tiles.iter().map(Vec::len).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Generates the three ray kinds of a scene with the scalar tracer.
pub fn ray_sets(scene: &CompiledScene, tile_size: u32) -> Vec<RaySet> {
    let mut primary = Vec::new();
    let mut shadow = Vec::new();
    let mut reflection = Vec::new();
    for tile in tiles(scene.width, scene.height, tile_size) {
        let (mut rays, mut pixels) = (Vec::new(), Vec::new());
        primary_rays(&scene.camera, &tile, &mut rays, &mut pixels);
        let (mut s, mut r) = (Vec::new(), Vec::new());
        let mut surfaces = Vec::new();
        for ray in &rays {
            let hit = scalar::intersect(scene, ray);
            if !hit.is_hit() {
                continue;
            }
            let surface = Surface::at(scene, ray, &hit);
            let d = ray.dir.normalize();
            let dir = d - 2.0 * d.dot(surface.n) * surface.n;
            let origin = surface.offset_origin(dir);
            r.push(Ray { origin, dir, t_min: 0.0, t_max: f32::INFINITY });
            surfaces.push(surface);
        }
        // Light by light, as the shader queues them.
        for l in &scene.lights {
            for surface in &surfaces {
                let ls = light::sample(l, surface.p);
                s.push(ls.shadow_ray(surface.offset_origin(ls.l)));
            }
        }
        primary.push(rays);
        shadow.push(s);
        reflection.push(r);
    }
    vec![
        RaySet { kind: Kind::Primary, tiles: primary },
        RaySet { kind: Kind::Shadow, tiles: shadow },
        RaySet { kind: Kind::Reflection, tiles: reflection },
    ]
}

/// The engines a benchmark can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchEngine {
    /// rt's packet engine with one packing for every kind.
    RtPacket(Packing),
    RtScalar,
    /// Embree `rtcIntersect1` / `rtcOccluded1`.
    Embree1,
    /// Embree `rtcIntersect8` / `rtcOccluded8` on rt's packets, with the coherent flag or not.
    Embree8 {
        coherent: bool,
    },
}

impl BenchEngine {
    /// The engine's name in reports; the packet engine with the packing a render uses for `kind`
    /// is plain `rt-packet`.
    pub fn name(self, kind: Kind) -> &'static str {
        let default = Packings::default();
        let rendered = match kind {
            Kind::Primary => default.primary,
            Kind::Shadow => default.shadow,
            Kind::Reflection => default.reflection,
        };
        match self {
            BenchEngine::RtPacket(p) if p == rendered => "rt-packet",
            BenchEngine::RtPacket(Packing::Group) => "rt-packet-group",
            BenchEngine::RtPacket(Packing::Sorted) => "rt-packet-sorted",
            BenchEngine::RtPacket(Packing::Plain) => "rt-packet-plain",
            BenchEngine::RtPacket(Packing::Single) => "rt-packet-single",
            BenchEngine::RtScalar => "rt-scalar",
            BenchEngine::Embree1 => "embree-1",
            BenchEngine::Embree8 { coherent: true } => "embree-8-coherent",
            BenchEngine::Embree8 { coherent: false } => "embree-8-incoherent",
        }
    }
}

/// One ray's answer: the closest hit's primitive and distance, or for any-hit rays whether
/// something was hit (`prim` 0, `t` 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Answer {
    pub hit: bool,
    pub prim: u32,
    pub t: f32,
}

impl Answer {
    pub fn from_hit(h: &Hit) -> Answer {
        Answer { hit: h.is_hit(), prim: h.prim, t: if h.is_hit() { h.t } else { 0.0 } }
    }

    pub fn blocked(b: bool) -> Answer {
        Answer { hit: b, prim: 0, t: 0.0 }
    }

    /// Same hit or miss, same primitive, `t` within `rel` relative.
    pub fn agrees(&self, o: &Answer, rel: f32) -> bool {
        self.hit == o.hit && (!self.hit || (self.prim == o.prim && self.same_t(o, rel)))
    }

    fn same_t(&self, o: &Answer, rel: f32) -> bool {
        (self.t - o.t).abs() <= rel * self.t.abs().max(o.t.abs())
    }

    /// [`Answer::agrees`], or both hit at the same `t` on two triangles that share an edge: a ray
    /// through the shared edge, where either answer is right and engines break the tie as they
    /// please.
    pub fn agrees_up_to_ties(&self, o: &Answer, rel: f32, scene: &CompiledScene) -> bool {
        self.agrees(o, rel)
            || (self.hit && o.hit && self.same_t(o, rel) && share_edge(scene, self.prim, o.prim))
    }
}

/// Whether primitives `a` and `b` are triangles with two vertices in common (to within a
/// millionth of the larger triangle's extent, since vertices are rebuilt as `v0 + e`).
pub fn share_edge(scene: &CompiledScene, a: u32, b: u32) -> bool {
    let n = scene.triangle_count() as u32;
    if a >= n || b >= n {
        return false;
    }
    let (va, vb) = (scene.triangles.vertices(a as usize), scene.triangles.vertices(b as usize));
    let extent = va.iter().chain(&vb).map(|v| v.abs().max_element()).fold(0.0f32, f32::max);
    let close = |p: glam::Vec3, q: glam::Vec3| (p - q).abs().max_element() <= 1e-6 * extent.max(1e-30);
    va.iter().filter(|p| vb.iter().any(|q| close(**p, *q))).count() >= 2
}

/// Traces one tile's rays with one engine.
pub trait TileTracer: Sync {
    /// The answers for `rays` into `out` (cleared first).
    fn trace(&self, kind: Kind, rays: &[Ray], out: &mut Vec<Answer>) {
        self.worker()(kind, rays, Some(out))
    }

    /// The tracer of one worker thread, which keeps its buffers from tile to tile. It converts
    /// its results to answers only when given somewhere to put them: timed runs measure the
    /// tracing, not the bench's bookkeeping.
    fn worker(&self) -> Box<Worker<'_>>;
}

/// A worker's tracer: traces one tile, and writes the answers when given a buffer.
pub type Worker<'a> = dyn FnMut(Kind, &[Ray], Option<&mut Vec<Answer>>) + 'a;

/// rt as a bench engine.
pub struct RtTracer<'a> {
    pub scene: &'a CompiledScene,
    pub engine: Engine,
    pub packing: Packing,
}

impl TileTracer for RtTracer<'_> {
    fn worker(&self) -> Box<Worker<'_>> {
        // One tracer and one result buffer per worker, reused from tile to tile as in a render.
        let mut tracer = Tracer::new(self.scene, self.engine);
        let (mut hits, mut blocked) = (Vec::new(), Vec::new());
        Box::new(move |kind, rays, out| {
            if kind.any_hit() {
                tracer.occluded(rays, self.packing, &mut blocked);
                if let Some(out) = out {
                    out.clear();
                    out.extend(blocked.iter().map(|&b| Answer::blocked(b)));
                }
            } else {
                tracer.intersect(rays, self.packing, &mut hits);
                if let Some(out) = out {
                    out.clear();
                    out.extend(hits.iter().map(Answer::from_hit));
                }
            }
        })
    }
}

/// Times `tracer` over every tile of `set` on `threads` pinned threads; returns the wall time and,
/// when `keep`, the answers in tile order.
fn run_once(
    tracer: &dyn TileTracer,
    set: &RaySet,
    threads: usize,
    keep: bool,
) -> (Duration, Vec<Vec<Answer>>) {
    let next = AtomicUsize::new(0);
    let cores = core_affinity::get_core_ids().unwrap_or_default();
    let start = Instant::now();
    let parts: Vec<Vec<(usize, Vec<Answer>)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|i| {
                let (next, cores) = (&next, &cores);
                s.spawn(move || {
                    if !cores.is_empty() {
                        core_affinity::set_for_current(cores[i % cores.len()]);
                    }
                    let mut mine = Vec::new();
                    let mut trace = tracer.worker();
                    loop {
                        let t = next.fetch_add(1, Ordering::Relaxed);
                        let Some(rays) = set.tiles.get(t) else { break };
                        if keep {
                            let mut out = Vec::new();
                            trace(set.kind, rays, Some(&mut out));
                            mine.push((t, out));
                        } else {
                            trace(set.kind, rays, None);
                        }
                    }
                    mine
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("bench worker panicked")).collect()
    });
    let time = start.elapsed();
    let mut answers = vec![Vec::new(); if keep { set.tiles.len() } else { 0 }];
    for (t, a) in parts.into_iter().flatten() {
        answers[t] = a;
    }
    (time, answers)
}

/// One line of the report.
#[derive(Clone, Debug)]
pub struct Measurement {
    pub engine: &'static str,
    pub kind: Kind,
    pub rays: usize,
    pub threads: usize,
    pub best: f64,
    pub median: f64,
    /// Fraction of rays agreeing with the reference engine (Embree's single-ray path when
    /// measured, else rt's scalar path), counting shared-edge ties as agreement.
    pub agreement: Option<f64>,
    /// The same without the allowance for ties.
    pub strict_agreement: Option<f64>,
    /// Against Embree's faster 8-wide flag, when measured.
    pub embree8_ratio: Option<f64>,
}

/// A whole benchmark report.
pub struct Report {
    pub scene: String,
    pub triangles: usize,
    pub spheres: usize,
    pub objects: usize,
    pub object_culling: bool,
    pub threads: usize,
    pub bvh: BvhQuality,
    pub build: Duration,
    /// Embree's high-quality BVH build over the same primitives, when measured.
    pub embree_build: Option<Duration>,
    pub bytes_per_triangle: f64,
    pub notes: Vec<String>,
    pub lines: Vec<Measurement>,
}

fn mrays(rays: usize, t: Duration) -> f64 {
    rays as f64 / t.as_secs_f64().max(1e-12) / 1e6
}

/// Best and median Mrays/s of a list of times.
fn best_median(rays: usize, mut times: Vec<Duration>) -> (f64, f64) {
    times.sort();
    (mrays(rays, times[0]), mrays(rays, times[times.len() / 2]))
}

/// Runs the benchmark of one scene file.
pub fn run(path: &Path, options: &BenchOptions) -> Result<Report, BenchError> {
    let desc = parse_file(path, &Limits::default())?;
    run_desc(&desc, &path.display().to_string(), options)
}

/// Runs the benchmark of a generated mesh of about `triangles` triangles ([`generated_mesh`]).
pub fn run_generated(triangles: usize, options: &BenchOptions) -> Result<Report, BenchError> {
    let label = format!("generated mesh of {triangles} triangles");
    let desc =
        crate::scene::parse_str(&generated_mesh(triangles), Path::new("generated.test"), &Limits::default())?;
    run_desc(&desc, &label, options)
}

/// A scene of about `triangles` triangles for benchmarks: a bumpy sphere tessellated as a
/// latitude–longitude grid of `2·n²` triangles, filling the frame of a 640×480 camera, lit by one
/// point light, with a partly specular material so that every ray kind occurs.
pub fn generated_mesh(triangles: usize) -> String {
    use std::fmt::Write as _;
    let n = ((triangles as f64 / 2.0).sqrt().round() as usize).max(2);
    let mut s = String::with_capacity(64 * 3 * n * n);
    s += "size 640 480\ncamera 0 -3 1.2 0 0 0 0 0 1 45\npoint 4 -4 6 1 1 1\n";
    s += "ambient .1 .1 .1\ndiffuse .6 .5 .4\nspecular .3 .3 .3\nshininess 30\n";
    for i in 0..=n {
        let theta = std::f32::consts::PI * i as f32 / n as f32;
        for j in 0..n {
            let phi = std::f32::consts::TAU * j as f32 / n as f32;
            let r = 1.0 + 0.05 * (7.0 * phi).sin() * (5.0 * theta).sin();
            let (x, y, z) = (r * theta.sin() * phi.cos(), r * theta.sin() * phi.sin(), r * theta.cos());
            let _ = writeln!(s, "vertex {x} {y} {z}");
        }
    }
    for i in 0..n {
        for j in 0..n {
            let (a, b) = (i * n + j, i * n + (j + 1) % n);
            let (c, d) = (a + n, b + n);
            let _ = writeln!(s, "tri {a} {c} {d}\ntri {a} {d} {b}");
        }
    }
    s
}

fn run_desc(
    desc: &crate::scene::SceneDesc,
    label: &str,
    options: &BenchOptions,
) -> Result<Report, BenchError> {
    if options.embree && !cfg!(feature = "embree") {
        return Err(BenchError::NoEmbree);
    }
    let scene = compile(
        desc,
        &CompileOptions {
            bvh_quality: options.bvh,
            object_culling: options.object_culling,
            intersection: options.intersection,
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
    #[cfg(feature = "embree")]
    let embree_input =
        if options.embree { Some(embree_bench::EmbreeInput::new(&scene, threads)?) } else { None };
    #[cfg(feature = "embree")]
    let embree_scene = match &embree_input {
        Some(input) => {
            let robust = options.intersection == crate::compile::Intersection::Watertight;
            let (s, build) = input.build(robust)?;
            embree_build = Some(build);
            notes.push(format!(
                "{}; high-quality BVH built in {:.1} ms; {}; rays traced on rt's pinned threads",
                input.device.description(),
                build.as_secs_f64() * 1e3,
                if robust {
                    "RTC_SCENE_FLAG_ROBUST (watertight, as rt's default test)"
                } else {
                    "Embree's default, non-robust intersection (as rt's Möller–Trumbore mode)"
                }
            ));
            Some(s)
        }
        None => None,
    };
    let rt_engine = |engine, packing| -> Box<dyn TileTracer + '_> {
        Box::new(RtTracer { scene: &scene, engine, packing })
    };
    #[allow(unused_mut)] // Embree engines are added with the `embree` feature.
    let mut engines: Vec<(BenchEngine, Box<dyn TileTracer + '_>)> = vec![
        (BenchEngine::RtPacket(Packing::Group), rt_engine(Engine::Packet, Packing::Group)),
        (BenchEngine::RtPacket(Packing::Sorted), rt_engine(Engine::Packet, Packing::Sorted)),
        (BenchEngine::RtPacket(Packing::Plain), rt_engine(Engine::Packet, Packing::Plain)),
        (BenchEngine::RtPacket(Packing::Single), rt_engine(Engine::Packet, Packing::Single)),
        (BenchEngine::RtScalar, rt_engine(Engine::Scalar, Packing::Plain)),
    ];
    #[cfg(feature = "embree")]
    if let Some(s) = &embree_scene {
        for e in [
            BenchEngine::Embree1,
            BenchEngine::Embree8 { coherent: false },
            BenchEngine::Embree8 { coherent: true },
        ] {
            engines.push((e, Box::new(embree_bench::EmbreeTracer { scene: s, engine: e })));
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
        let (_, reference) = run_once(engines[reference_engine].1.as_ref(), set, threads, true);
        let mut times: Vec<Vec<Duration>> = vec![Vec::new(); engines.len()];
        let mut agreement = vec![None; engines.len()];
        let mut strict = vec![None; engines.len()];
        for (i, (e, tracer)) in engines.iter().enumerate() {
            let (_, answers) = run_once(tracer.as_ref(), set, threads, true);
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
                times[i].push(run_once(tracer.as_ref(), set, threads, false).0);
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
                }
            })
            .collect();
        // `embree-8` is Embree's 8-wide path with the faster of its two context flags.
        let embree8 = measured
            .iter()
            .filter(|m| m.engine.starts_with("embree-8-"))
            .max_by(|a, b| a.best.total_cmp(&b.best))
            .cloned();
        if let Some(e8) = embree8 {
            for m in measured.iter_mut().filter(|m| m.engine.starts_with("rt-")) {
                m.embree8_ratio = Some(m.best / e8.best);
            }
            measured.push(Measurement { engine: "embree-8", ..e8 });
        }
        lines.extend(measured);
    }
    Ok(Report {
        scene: label.to_string(),
        triangles: scene.triangle_count(),
        spheres: scene.sphere_count(),
        objects: scene.objects.len(),
        object_culling: scene.object_culling,
        threads,
        bvh: options.bvh,
        build: scene.bvh_build_time,
        embree_build,
        bytes_per_triangle: scene.trace_bytes() as f64 / scene.primitive_count().max(1) as f64,
        notes,
        lines,
    })
}

impl Report {
    /// A table for people.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}: {} triangles, {} spheres, {} objects (culling {}); BVH ({:?}) {:.1} ms, {:.1} bytes per primitive; {} thread{}",
            self.scene,
            self.triangles,
            self.spheres,
            self.objects,
            if self.object_culling { "on" } else { "off" },
            self.bvh,
            self.build.as_secs_f64() * 1e3,
            self.bytes_per_triangle,
            self.threads,
            if self.threads == 1 { "" } else { "s" }
        );
        for n in &self.notes {
            let _ = writeln!(s, "  {n}");
        }
        let _ = writeln!(
            s,
            "{:<11} {:>8}  {:<19} {:>10} {:>10} {:>9} {:>10} {:>10}",
            "kind", "rays", "engine", "best Mr/s", "median", "vs scalar", "vs embree8", "agreement"
        );
        for m in &self.lines {
            let scalar = self
                .lines
                .iter()
                .find(|o| o.kind == m.kind && o.engine == "rt-scalar")
                .map_or(f64::NAN, |o| m.best / o.best);
            let e8 = m.embree8_ratio.map_or("".to_string(), |r| format!("{r:.2}x"));
            let agree = m.agreement.map_or("".to_string(), |a| format!("{:.4}%", 100.0 * a));
            let _ = writeln!(
                s,
                "{:<11} {:>8}  {:<19} {:>10.2} {:>10.2} {:>8.2}x {:>10} {:>10}",
                m.kind.name(),
                m.rays,
                m.engine,
                m.best,
                m.median,
                scalar,
                e8,
                agree
            );
        }
        s
    }

    /// One JSON object per line.
    pub fn json(&self) -> String {
        let mut s = String::new();
        for m in &self.lines {
            let _ = write!(
                s,
                "{{\"scene\":{:?},\"engine\":\"{}\",\"kind\":\"{}\",\"rays\":{},\"threads\":{},\"mrays_per_s\":{:.4},\"median_mrays_per_s\":{:.4},\"bvh\":\"{:?}\",\"bvh_build_ms\":{:.3},\"bytes_per_primitive\":{:.2}",
                self.scene,
                m.engine,
                m.kind.name(),
                m.rays,
                m.threads,
                m.best,
                m.median,
                self.bvh,
                self.build.as_secs_f64() * 1e3,
                self.bytes_per_triangle
            );
            if let Some(b) = self.embree_build {
                let _ = write!(s, ",\"embree_bvh_build_ms\":{:.3}", b.as_secs_f64() * 1e3);
            }
            if let Some(r) = m.embree8_ratio {
                let _ = write!(s, ",\"embree8_ratio\":{r:.4}");
            }
            if let Some(a) = m.agreement {
                let _ = write!(s, ",\"agreement\":{a:.6}");
            }
            if let Some(a) = m.strict_agreement {
                let _ = write!(s, ",\"strict_agreement\":{a:.6}");
            }
            s.push_str("}\n");
        }
        s
    }
}

#[cfg(feature = "embree")]
pub mod embree_bench {
    //! Embree as a bench engine: the same compiled triangles (and spheres as user geometry calling
    //! rt's own sphere test), the same rays, the same packets.

    use super::{Answer, BenchEngine, Kind, TileTracer, Worker};
    use crate::compile::CompiledScene;
    use crate::embree::{Device, Quality, Scene, SphereFn};
    use crate::trace::Ray;
    use crate::trace::sphere::{self, Sph};
    use glam::Vec3;

    /// What Embree's scene is built from; the scene borrows the sphere callback.
    pub struct EmbreeInput {
        pub device: Device,
        positions: Vec<Vec3>,
        indices: Vec<[u32; 3]>,
        bounds: Vec<(Vec3, Vec3)>,
        sphere_fn: Box<SphereFn<'static>>,
    }

    impl EmbreeInput {
        /// One Embree device with as many build threads as rt's tracing threads.
        pub fn new(scene: &CompiledScene, threads: usize) -> Result<Self, crate::embree::EmbreeError> {
            let device = Device::new(&format!("threads={threads}"))?;
            let mut positions = Vec::with_capacity(scene.triangle_count() * 3);
            let mut indices = Vec::with_capacity(scene.triangle_count());
            for i in 0..scene.triangle_count() {
                let base = positions.len() as u32;
                positions.extend_from_slice(&scene.triangles.vertices(i));
                indices.push([base, base + 1, base + 2]);
            }
            let bounds = (0..scene.sphere_count())
                .map(|j| {
                    let m = scene.sphere_world_from_unit[j];
                    let lin = glam::Mat3::from(m.matrix3);
                    let half = Vec3::new(lin.row(0).length(), lin.row(1).length(), lin.row(2).length());
                    let c = Vec3::from(m.translation);
                    // Widened a little so rounding never clips the ellipsoid.
                    (c - half * 1.0001, c + half * 1.0001)
                })
                .collect();
            let spheres = scene.spheres.clone();
            let sphere_fn: Box<SphereFn<'static>> = Box::new(move |i, o, d, t_min, t_max| {
                sphere::intersect1(&Sph::load(&spheres, i as usize), o.to_array(), d.to_array(), t_min, t_max)
            });
            Ok(EmbreeInput { device, positions, indices, bounds, sphere_fn })
        }

        /// Builds Embree's high-quality BVH; returns the scene and its build time. `robust` sets
        /// `RTC_SCENE_FLAG_ROBUST` (Embree's watertight mode), the counterpart of rt's watertight
        /// test; without it Embree runs its faster, non-watertight default.
        pub fn build(
            &self,
            robust: bool,
        ) -> Result<(Scene<'_>, std::time::Duration), crate::embree::EmbreeError> {
            let start = std::time::Instant::now();
            let sphere_fn = (!self.bounds.is_empty()).then_some(&*self.sphere_fn);
            let scene = Scene::new(
                &self.device,
                &self.positions,
                &self.indices,
                &self.bounds,
                sphere_fn,
                Quality::High,
                robust,
            )?;
            Ok((scene, start.elapsed()))
        }
    }

    /// rt's open interval `(t_min, t_max)` as the closed one Embree tests, `[tnear, tfar]`:
    /// without this, a ray that starts exactly on a surface (every reflection and shadow ray of
    /// an axis-aligned quad at z = 0, whose hit points have no rounding error to offset) hits it
    /// at `t = 0` in Embree's robust mode and misses it in rt.
    fn closed(r: &Ray) -> (f32, f32) {
        let t_max = if r.t_max.is_finite() { r.t_max.next_down() } else { r.t_max };
        (r.t_min.next_up(), t_max)
    }

    pub struct EmbreeTracer<'a> {
        pub scene: &'a Scene<'a>,
        pub engine: BenchEngine,
    }

    impl EmbreeTracer<'_> {
        /// The answers of this Embree engine for one stream of rays of `kind`.
        pub fn answers(&self, kind: Kind, rays: &[Ray]) -> Vec<Answer> {
            let mut out = Vec::new();
            self.trace(kind, rays, &mut out);
            out
        }
    }

    impl TileTracer for EmbreeTracer<'_> {
        fn worker(&self) -> Box<Worker<'_>> {
            // Embree's own results, kept per worker; converted to answers only when asked.
            let mut hits: Vec<Option<(u32, f32)>> = Vec::new();
            let mut blocked: Vec<bool> = Vec::new();
            Box::new(move |kind, rays, out| {
                hits.clear();
                blocked.clear();
                self.trace_native(kind, rays, &mut hits, &mut blocked);
                if let Some(out) = out {
                    out.clear();
                    if kind.any_hit() {
                        out.extend(blocked.iter().map(|&b| Answer::blocked(b)));
                    } else {
                        out.extend(hits.iter().map(|h| match *h {
                            Some((prim, t)) => Answer { hit: true, prim, t },
                            None => Answer { hit: false, prim: 0, t: 0.0 },
                        }));
                    }
                }
            })
        }
    }

    impl EmbreeTracer<'_> {
        /// Traces `rays`, appending to `blocked` (shadow rays) or `hits` (the others).
        fn trace_native(
            &self,
            kind: Kind,
            rays: &[Ray],
            hits: &mut Vec<Option<(u32, f32)>>,
            blocked: &mut Vec<bool>,
        ) {
            let scene = self.scene;
            match self.engine {
                BenchEngine::Embree1 => {
                    for r in rays {
                        let (t_min, t_max) = closed(r);
                        if kind.any_hit() {
                            blocked.push(scene.occluded1(r.origin, r.dir, t_min, t_max));
                        } else {
                            hits.push(scene.intersect1(r.origin, r.dir, t_min, t_max));
                        }
                    }
                }
                BenchEngine::Embree8 { coherent } => {
                    for chunk in rays.chunks(8) {
                        let mut valid = [false; 8];
                        let mut org = [[0.0; 8]; 3];
                        let mut dir = [[0.0; 8]; 3];
                        let mut t_min = [0.0; 8];
                        let mut t_max = [0.0; 8];
                        for (l, r) in chunk.iter().enumerate() {
                            valid[l] = true;
                            for a in 0..3 {
                                org[a][l] = r.origin[a];
                                dir[a][l] = r.dir[a];
                            }
                            (t_min[l], t_max[l]) = closed(r);
                        }
                        if kind.any_hit() {
                            let b = scene.occluded8(&valid, &org, &dir, &t_min, &t_max, coherent);
                            blocked.extend_from_slice(&b[..chunk.len()]);
                        } else {
                            let h = scene.intersect8(&valid, &org, &dir, &t_min, &t_max, coherent);
                            hits.extend_from_slice(&h[..chunk.len()]);
                        }
                    }
                }
                _ => unreachable!("not an Embree engine"),
            }
        }
    }
}
