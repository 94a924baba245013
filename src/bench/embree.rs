//! Embree as a bench engine: the same compiled triangles (and spheres as user geometry calling
//! rt's own sphere test), the same rays, the same packets.

use super::agreement::Answer;
use super::engine::{BenchEngine, Engines, TileTracer, Worker};
use super::rays::Kind;
use crate::compile::{CompiledScene, Intersection};
use crate::embree::{Device, Quality, Scene, SphereFn};
use crate::trace::Ray;
use crate::trace::sphere::{self, Sph};
use glam::Vec3;
use std::time::Duration;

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
            positions.extend_from_slice(&scene.triangle_vertices(i));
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
    pub fn build(&self, robust: bool) -> Result<(Scene<'_>, Duration), crate::embree::EmbreeError> {
        self.build_with(robust, Quality::High)
    }

    /// [`EmbreeInput::build`] at another build quality.
    pub fn build_with(
        &self,
        robust: bool,
        quality: Quality,
    ) -> Result<(Scene<'_>, Duration), crate::embree::EmbreeError> {
        let start = std::time::Instant::now();
        let sphere_fn = (!self.bounds.is_empty()).then_some(&*self.sphere_fn);
        let scene = Scene::new(
            &self.device,
            &self.positions,
            &self.indices,
            &self.bounds,
            sphere_fn,
            quality,
            robust,
        )?;
        Ok((scene, start.elapsed()))
    }
}

/// Embree's scenes of one compiled scene, in the mode paired with rt's triangle test (robust for
/// watertight) and in the other one, with their build times and the report's note on them.
pub struct EmbreeScenes<'a> {
    pub paired: Scene<'a>,
    pub other: Scene<'a>,
    /// The paired mode is Embree's robust one (rt runs its watertight test).
    pub robust: bool,
    /// The paired scene's high-quality build.
    pub build: Duration,
    /// A medium-quality build in the paired mode, timed only, beside rt's default build.
    pub medium_build: Duration,
    /// The device, the builds and the modes, for the report's notes.
    pub note: String,
}

impl EmbreeInput {
    /// Builds [`EmbreeScenes`] for rt's triangle test `intersection`.
    pub fn scenes(&self, intersection: Intersection) -> Result<EmbreeScenes<'_>, crate::embree::EmbreeError> {
        let robust = intersection == Intersection::Watertight;
        let (paired, build) = self.build(robust)?;
        let (other, other_build) = self.build(!robust)?;
        let medium_build = self.build_with(robust, Quality::Medium)?.1;
        let note = format!(
            "{}; high-quality BVH built in {:.1} ms ({:.1} ms in the other mode, medium quality \
             {:.1} ms); {} (embree-*), \
             {} (embree-{}-*); rays traced on rt's pinned threads",
            self.device.description(),
            build.as_secs_f64() * 1e3,
            other_build.as_secs_f64() * 1e3,
            medium_build.as_secs_f64() * 1e3,
            if robust {
                "RTC_SCENE_FLAG_ROBUST (watertight, as rt's default test)"
            } else {
                "Embree's default, non-robust intersection (as rt's Möller–Trumbore mode)"
            },
            if robust { "Embree's default mode" } else { "RTC_SCENE_FLAG_ROBUST" },
            if robust { "default" } else { "robust" },
        );
        Ok(EmbreeScenes { paired, other, robust, build, medium_build, note })
    }
}

impl EmbreeScenes<'_> {
    /// Embree's engines: the single-ray path and the 8- and 16-wide paths with and without the
    /// coherent flag on the paired scene, then the wide paths on the other one.
    pub fn engines(&self) -> Engines<'_> {
        let mut engines: Engines<'_> = Vec::new();
        for e in [
            BenchEngine::Embree1,
            BenchEngine::Embree8 { coherent: false },
            BenchEngine::Embree8 { coherent: true },
            BenchEngine::Embree16 { coherent: false },
            BenchEngine::Embree16 { coherent: true },
        ] {
            engines.push((e, Box::new(EmbreeTracer { scene: &self.paired, engine: e })));
        }
        for wide in [8, 16] {
            for coherent in [false, true] {
                let e = BenchEngine::EmbreeOther { wide, coherent, robust: !self.robust };
                engines.push((e, Box::new(EmbreeTracer { scene: &self.other, engine: e })));
            }
        }
        engines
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

/// The arguments of an N-wide Embree call: valid lanes, origins, directions, `tnear`, `tfar`.
type Soa<const N: usize> = ([bool; N], [[f32; N]; 3], [[f32; N]; 3], [f32; N], [f32; N]);

/// Up to `N` rays as the SoA arrays of an N-wide call, the missing lanes invalid.
fn soa<const N: usize>(rays: &[Ray]) -> Soa<N> {
    let mut valid = [false; N];
    let mut org = [[0.0; N]; 3];
    let mut dir = [[0.0; N]; 3];
    let mut t_min = [0.0; N];
    let mut t_max = [0.0; N];
    for (l, r) in rays.iter().enumerate() {
        valid[l] = true;
        for a in 0..3 {
            org[a][l] = r.origin[a];
            dir[a][l] = r.dir[a];
        }
        (t_min[l], t_max[l]) = closed(r);
    }
    (valid, org, dir, t_min, t_max)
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
            BenchEngine::Embree8 { coherent } | BenchEngine::EmbreeOther { wide: 8, coherent, .. } => {
                trace_wide::<8>(
                    kind,
                    rays,
                    hits,
                    blocked,
                    |(valid, org, dir, t_min, t_max)| {
                        scene.occluded8(valid, org, dir, t_min, t_max, coherent)
                    },
                    |(valid, org, dir, t_min, t_max)| {
                        scene.intersect8(valid, org, dir, t_min, t_max, coherent)
                    },
                );
            }
            BenchEngine::Embree16 { coherent } | BenchEngine::EmbreeOther { coherent, .. } => {
                trace_wide::<16>(
                    kind,
                    rays,
                    hits,
                    blocked,
                    |(valid, org, dir, t_min, t_max)| {
                        scene.occluded16(valid, org, dir, t_min, t_max, coherent)
                    },
                    |(valid, org, dir, t_min, t_max)| {
                        scene.intersect16(valid, org, dir, t_min, t_max, coherent)
                    },
                );
            }
            _ => unreachable!("not an Embree engine"),
        }
    }
}

/// Traces `rays` in chunks of `N` through an N-wide Embree call: `occluded` for shadow rays,
/// appending to `blocked`, or `intersect` for the others, appending to `hits`.
fn trace_wide<const N: usize>(
    kind: Kind,
    rays: &[Ray],
    hits: &mut Vec<Option<(u32, f32)>>,
    blocked: &mut Vec<bool>,
    occluded: impl Fn(&Soa<N>) -> [bool; N],
    intersect: impl Fn(&Soa<N>) -> [Option<(u32, f32)>; N],
) {
    for chunk in rays.chunks(N) {
        let packet = soa::<N>(chunk);
        if kind.any_hit() {
            blocked.extend_from_slice(&occluded(&packet)[..chunk.len()]);
        } else {
            hits.extend_from_slice(&intersect(&packet)[..chunk.len()]);
        }
    }
}
