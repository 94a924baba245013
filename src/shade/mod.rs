//! Colours from hits: the course's shading formula, evaluated breadth-first over streams.
//!
//! For each tile the primary rays are traced as one coherent stream; every hit adds its ambient and
//! emission, queues one shadow ray per light whose unshadowed contribution is not zero, and, while
//! the ray tree is shallower than `maxdepth`, queues a mirror ray weighted by the specular colour.
//! The shadow stream and then the mirror stream are traced whole, and their results scattered back
//! to the pixels. Per pixel the terms are summed in one fixed order (depth, then ray, then light),
//! so every engine and every thread count gives the same image bit for bit.
//!
//! The formula, per hit with throughput `T`:
//! `T · (A + E + Σᵢ Vᵢ · Lᵢ / att(r) · (D · max(N·Lᵢ, 0) + S · max(N·Hᵢ, 0)^s))`, then the mirror ray
//! carries `T · S`.
//!
//! The format's extension, only in scenes that use it ([`crate::compile::Features`]):
//! - A texel `K` of a model multiplies `A` and `D`.
//! - An area light adds `N` shadow rays per hit, each with `1/N` of its light ([`light`]).
//! - A translucent surface (`translucency t`) weights every term above, the mirror ray included,
//!   by `1 − t`, and passes `T · t` on: straight through, or for a `dielectric` split by the
//!   Fresnel reflectance `F` ([`optics`]) into `T · t · F` added to the mirror ray and
//!   `T · t · (1 − F)` along the refracted ray. Each ray carries the index of the medium it is in.
//! - Shadow rays pass translucent occluders, keeping `t` of the light at each surface they cross
//!   (straight on, unrefracted), up to [`MAX_SHADOW_CROSSINGS`] surfaces.
//!
//! Every factor of those products is held to `f32::MAX` (`finite`): a light's colour over a
//! tiny attenuation, or a path through many large specular colours, can exceed the range of
//! `f32`, and ∞ times a zero channel would be NaN. A tile's pixels are held to it too.

pub mod light;
pub mod optics;

/// Which of a pixel's samples a pass traces (`--spp`): sample `index` of `count`.
///
/// With one sample per pixel (the course's image) the ray passes through the pixel centre. With
/// `n` samples, sample `k` of pixel (x, y) is point `k` of a correlated multi-jittered pattern of
/// `n` points (Kensler, "Correlated Multi-Jittered Sampling", Pixar 2013) chosen by a hash of the
/// pixel alone: stratified in 2D and in each axis, and the same whatever the tile, thread or engine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelSample {
    pub index: u32,
    pub count: u32,
}

impl PixelSample {
    /// The one sample of the course's image: through the pixel centre.
    pub const CENTRE: PixelSample = PixelSample { index: 0, count: 1 };

    /// The sample's position in pixel (x, y), in [0, 1)² from the pixel's top left corner.
    #[inline]
    pub fn offset(&self, x: u32, y: u32) -> (f32, f32) {
        if self.count <= 1 {
            return (0.5, 0.5);
        }
        let [u, v] = light::cmj(self.index, self.count, light::hash(&[x, y, PIXEL_SALT]));
        (u, v)
    }
}

/// `v` (non-negative) held to `f32::MAX`: a factor that can be multiplied by a zero channel
/// without giving NaN. Finite values pass unchanged.
#[inline(always)]
pub(crate) fn finite(v: Vec3) -> Vec3 {
    v.min(Vec3::splat(f32::MAX))
}

/// Keeps the pixel patterns apart from the area-light patterns, which hash the pixel too.
const PIXEL_SALT: u32 = 0x5bd1_e995;

use crate::compile::camera::primary_rays_for;
use crate::compile::{AreaSampling, CompiledScene, Light, NO_HIT};
use crate::simd::LANES;
use crate::trace::sphere::Sph;
use crate::trace::stream::{GROUP, Packing, Packings, Tracer};
use crate::trace::{Hit, Ray};
use crate::util::float::gamma;
use crate::util::rect::PixelRect;
use glam::Vec3;

/// Surfaces a shadow ray may cross before it counts as blocked.
pub const MAX_SHADOW_CROSSINGS: usize = 16;

/// A hit turned into what shading needs, in world space.
#[derive(Clone, Copy, Debug)]
pub struct Surface {
    pub p: Vec3,
    /// Bound on the absolute error of each component of `p`.
    pub p_err: Vec3,
    /// Unit geometric normal, on the side the ray came from.
    pub ng: Vec3,
    /// Unit shading normal, on the same side as `ng`.
    pub n: Vec3,
    pub material: u32,
}

impl Surface {
    /// Reconstructs the hit point from the primitive (barycentrics on triangles, reprojection on
    /// spheres) rather than from `o + t·d`, which keeps its error small and bounded (pbrt-v4,
    /// "Managing rounding error").
    pub fn at(scene: &CompiledScene, ray: &Ray, hit: &Hit) -> Surface {
        debug_assert!(hit.prim != NO_HIT);
        let prim = hit.prim as usize;
        let (p, p_err, ng, n) = if prim < scene.triangle_count() {
            let [v0, v1, v2] = scene.triangle_vertices(prim);
            let (e1, e2) = (v1 - v0, v2 - v0);
            let (u, v) = (hit.u, hit.v);
            let p = v0 + u * e1 + v * e2;
            let p_err = gamma(7) * (v0.abs() + (u * e1).abs() + (v * e2).abs());
            let ng = e1.cross(e2).normalize_or_zero();
            let n = match scene.vertex_normals_of(prim) {
                Some([n0, n1, n2]) => ((1.0 - u - v) * n0 + u * n1 + v * n2).normalize_or(ng),
                None => ng,
            };
            (p, p_err, ng, n)
        } else {
            let j = prim - scene.triangle_count();
            let s = Sph::load(&scene.spheres, j);
            let (r0, r1, r2) = (Vec3::from(s.m[0]), Vec3::from(s.m[1]), Vec3::from(s.m[2]));
            let unit = |q: Vec3| Vec3::new(r0.dot(q), r1.dot(q), r2.dot(q));
            let pu = (unit(ray.origin - Vec3::from(s.c)) + hit.t * unit(ray.dir)).normalize();
            let m = scene.sphere_world_from_unit[j];
            let p = m.transform_point3(pu);
            let lin = glam::Mat3::from(m.matrix3);
            let abs_lin = glam::Mat3::from_cols(lin.x_axis.abs(), lin.y_axis.abs(), lin.z_axis.abs());
            let p_err = gamma(8) * (abs_lin * pu.abs() + Vec3::from(m.translation).abs());
            let n = (pu.x * r0 + pu.y * r1 + pu.z * r2).normalize();
            (p, p_err, n, n)
        };
        // Interpolated normals define the front: the geometric normal is turned to their side
        // first, then both to the side the ray came from.
        let ng = if ng.dot(n) < 0.0 { -ng } else { ng };
        let flip = if ng.dot(ray.dir) > 0.0 { -1.0 } else { 1.0 };
        Surface { p, p_err, ng: ng * flip, n: n * flip, material: scene.material_of(prim) }
    }

    /// A ray origin for leaving the surface in direction `w`: `p` pushed along the geometric
    /// normal past its error bound, to the side of `w`, and rounded away from the surface.
    pub fn offset_origin(&self, w: Vec3) -> Vec3 {
        let d = self.ng.abs().dot(self.p_err);
        let mut offset = d * self.ng;
        if w.dot(self.ng) < 0.0 {
            offset = -offset;
        }
        let mut po = self.p + offset;
        for a in 0..3 {
            if offset[a] > 0.0 {
                po[a] = po[a].next_up();
            } else if offset[a] < 0.0 {
                po[a] = po[a].next_down();
            }
        }
        po
    }
}

/// Rays of each kind traced for a tile (or a whole image). `reflection` counts every secondary ray
/// of the ray tree (mirror, Fresnel-reflected, refracted and passed-through rays); `shadow` counts
/// area-light samples and, in scenes with translucency, the continuations of shadow rays past
/// translucent surfaces.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RayCounts {
    pub primary: u64,
    pub shadow: u64,
    pub reflection: u64,
    /// Pixels whose rays reached [`MAX_RAYS_PER_PIXEL`] (not rays; not in [`RayCounts::total`]).
    pub capped: u64,
}

impl RayCounts {
    pub fn total(&self) -> u64 {
        self.primary + self.shadow + self.reflection
    }

    pub fn add(&mut self, o: &RayCounts) {
        self.primary += o.primary;
        self.shadow += o.shadow;
        self.reflection += o.reflection;
        self.capped += o.capped;
    }
}

/// What a ray of the ray tree carries to its pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathState {
    /// Tile-local pixel.
    pub pixel: u32,
    pub throughput: Vec3,
    /// Index of refraction of the medium the ray travels in: 1 outside every dielectric.
    pub medium: f32,
}

/// What a hit passes on: the weight of its own (course) terms and the rays it spawns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scatter {
    /// The throughput of the hit's ambient, emission and light terms: `T`, or `T · (1 − t)` on a
    /// translucent surface.
    pub local: Vec3,
    /// The mirror ray (specular and Fresnel reflection together), if any.
    pub reflected: Option<(Ray, PathState)>,
    /// The ray through the surface (refracted, or straight on), if any.
    pub transmitted: Option<(Ray, PathState)>,
}

/// The rays a hit spawns (none unless `secondary`, i.e. the ray tree may grow): `d` is the unit
/// direction of the incoming ray.
#[inline]
pub fn scatter(
    scene: &CompiledScene,
    surface: &Surface,
    d: Vec3,
    path: &PathState,
    secondary: bool,
) -> Scatter {
    let m = &scene.materials[surface.material as usize];
    let optics = scene.optics_of(surface.material);
    let t = optics.translucency;
    let local = if t == 0.0 { path.throughput } else { path.throughput * (1.0 - t) };
    // Each ray's throughput is finite (see the module's notes), so is `local`.
    let mut out = Scatter { local, reflected: None, transmitted: None };
    if !secondary {
        return out;
    }
    let mut reflect = scene.features.reflection && m.specular != Vec3::ZERO;
    let mut mirror = if reflect { finite(local * m.specular) } else { Vec3::ZERO };
    if t > 0.0 {
        let through = path.throughput * t;
        let (dir, weight, medium) = if optics.ior == 0.0 {
            (Some(d), through, path.medium)
        } else {
            // Leaving the medium the ray is in, or entering this one from outside.
            let (from, to) = if path.medium == 1.0 { (1.0, optics.ior) } else { (path.medium, 1.0) };
            let i = optics::interface(d, surface.n, from / to);
            if i.reflectance > 0.0 {
                mirror += through * i.reflectance;
                reflect = true;
            }
            let dir = i.refracted.filter(|_| i.reflectance < 1.0);
            (dir, through * (1.0 - i.reflectance), to)
        };
        if let Some(dir) = dir {
            let ray = Ray { origin: surface.offset_origin(dir), dir, t_min: 0.0, t_max: f32::INFINITY };
            out.transmitted =
                Some((ray, PathState { pixel: path.pixel, throughput: finite(weight), medium }));
        }
    }
    if reflect {
        let r = optics::reflect(d, surface.n);
        let origin = surface.offset_origin(r);
        let ray = Ray { origin, dir: r, t_min: 0.0, t_max: f32::INFINITY };
        out.reflected = Some((ray, PathState { throughput: finite(mirror), ..*path }));
    }
    out
}

/// In scenes with translucent materials, a secondary ray at depth `k` whose weight is below
/// `MIN_SPLIT_THROUGHPUT · gᵏ` in every channel is not traced ([`split_floor`]), where `g` is
/// the scene's [`CompiledScene::split_gain`] (1 unless some coefficient exceeds 1). A split never
/// gives its two rays more than `g` times the parent's weight in any channel, so the weights of
/// one pixel's rays at depth `k` sum to at most `gᵏ` per channel, and at most `3 / MIN_SPLIT_THROUGHPUT`
/// (3072, [`MAX_LEVEL_WIDTH`]) of them pass the floor: the ray tree of a pixel is bounded
/// whatever the coefficients. With `g = 1` a dropped ray could add at most a quarter of an 8-bit
/// step to its pixel, and the image is what it was before the gain was introduced.
pub const MIN_SPLIT_THROUGHPUT: f32 = 1.0 / 1024.0;

/// Most rays of one pixel's ray tree at one depth in a translucent scene (see
/// [`MIN_SPLIT_THROUGHPUT`]); 1 in other scenes, where a hit spawns at most one secondary ray.
pub const MAX_LEVEL_WIDTH: u64 = 3 * 1024;

/// The cap on the rays one pixel may trace beyond its primary ray and that ray's shadow rays:
/// every secondary ray counts with the shadow rays its hit will queue ([`shadow_rays_per_point`]),
/// the continuations of shadow rays through translucent surfaces (at most
/// [`MAX_SHADOW_CROSSINGS`] each) do not. A secondary ray that
/// would pass the cap is not traced; [`RayCounts::capped`] counts the pixels that reached it.
/// The order in which one pixel's rays are spawned does not depend on the tile or the thread,
/// so capped pixels are the same in every run.
pub const MAX_RAYS_PER_PIXEL: u64 = 1 << 20;

/// Shadow rays queued per shading point: one per light, `area_samples` per area light.
pub fn shadow_rays_per_point(scene: &CompiledScene) -> u64 {
    if !scene.features.shadows {
        return 0;
    }
    let area = scene.lights.iter().filter(|l| matches!(l, Light::Area { .. })).count() as u64;
    let other = scene.lights.len() as u64 - area;
    other.saturating_add(area.saturating_mul(u64::from(scene.area_samples)))
}

/// The weight below which a ray at depth `depth` of a scene of gain `gain` is not traced.
#[inline]
pub fn split_floor(gain: f32, depth: u32) -> f32 {
    if gain == 1.0 {
        MIN_SPLIT_THROUGHPUT
    } else {
        MIN_SPLIT_THROUGHPUT * gain.powi(depth.min(i32::MAX as u32) as i32)
    }
}

/// A hit to light: its surface, incoming direction, pixel, the throughput of its light terms and
/// its diffuse colour (textured or not).
#[derive(Clone, Copy)]
struct Lit {
    surface: Surface,
    d: Vec3,
    pixel: u32,
    weight: Vec3,
    diffuse: Vec3,
}

/// Shadow rays queued for one trace, with what each carries to its pixel.
#[derive(Default)]
struct ShadowQueue {
    rays: Vec<Ray>,
    /// Tile-local pixel and unshadowed contribution of each shadow ray.
    paths: Vec<(u32, Vec3)>,
    /// The light point each shadow ray ends at (`None` at infinity), only with translucency.
    targets: Vec<Option<Vec3>>,
}

impl ShadowQueue {
    fn clear(&mut self) {
        self.rays.clear();
        self.paths.clear();
        self.targets.clear();
    }

    fn len(&self) -> usize {
        self.rays.len()
    }

    fn is_empty(&self) -> bool {
        self.rays.is_empty()
    }

    /// Queues the shadow ray of light sample `ls` at `lit`, which brings `c` to its pixel if
    /// nothing blocks it; the ray's end point is kept only with `translucency`.
    #[inline]
    fn push(&mut self, lit: &Lit, ls: &light::LightSample, c: Vec3, translucency: bool) {
        self.rays.push(ls.shadow_ray(lit.surface.offset_origin(ls.l)));
        self.paths.push((lit.pixel, c));
        if translucency {
            self.targets.push(ls.position);
        }
    }
}

/// Per-worker buffers, reused from tile to tile.
#[derive(Default)]
pub struct TileScratch {
    /// The hits of the current depth that lights may reach.
    surfaces: Vec<Lit>,
    rays: Vec<Ray>,
    /// What each ray in `rays` carries.
    paths: Vec<PathState>,
    hits: Vec<Hit>,
    shadow: ShadowQueue,
    blocked: Vec<bool>,
    /// The share of light each shadow ray lets through, only with translucency.
    transmitted: Vec<f32>,
    /// Shadow rays still crossing translucent surfaces: index, ray, target.
    crossing: Vec<(u32, Ray, Option<Vec3>)>,
    crossing_next: Vec<(u32, Ray, Option<Vec3>)>,
    crossing_rays: Vec<Ray>,
    next_rays: Vec<Ray>,
    next_paths: Vec<PathState>,
    pixels: Vec<u32>,
    /// What each pixel of the tile may still trace (see [`MAX_RAYS_PER_PIXEL`]).
    budget: Vec<u32>,
    /// Adaptive area sampling: each hit and area light's pilot, then whether its rays agreed.
    pilots: Vec<Pilot>,
    agreed: Vec<Option<f32>>,
}

impl TileScratch {
    /// Queues the primary rays of `sample` of every pixel of `tile` and gives every pixel its
    /// full ray budget; returns the number of primary rays.
    fn start_tile(&mut self, scene: &CompiledScene, tile: &PixelRect, sample: PixelSample) -> u64 {
        self.rays.clear();
        self.pixels.clear();
        primary_rays_for(&scene.camera, tile, |x, y| sample.offset(x, y), &mut self.rays, &mut self.pixels);
        self.paths.clear();
        self.paths.extend(self.pixels.iter().map(|&pixel| PathState {
            pixel,
            throughput: Vec3::ONE,
            medium: 1.0,
        }));
        self.budget.clear();
        self.budget.resize(tile.pixel_count(), MAX_RAYS_PER_PIXEL as u32);
        self.rays.len() as u64
    }
}

/// The pilot rays of one hit (`lit`, an index into the hits to light) and one area light: a run
/// of `count` shadow rays from `first`, of the light's pattern `pattern`.
#[derive(Clone, Copy)]
struct Pilot {
    lit: u32,
    light: u32,
    pattern: u32,
    first: u32,
    count: u32,
}

/// Renders one sample of each pixel of a tile into `out` (linear RGB, row-major within the tile,
/// unclamped). Area lights take `areasamples` samples per pixel sample, from patterns that differ
/// per pixel sample when there are several.
///
/// Depth by depth: trace the stream, shade its hits (their own terms, and the secondary rays of
/// the next depth), queue their shadow rays, trace those; with adaptive area sampling, queue and
/// trace the rest of the samples where the pilots disagree.
pub fn shade_tile(
    tracer: &mut Tracer,
    packings: &Packings,
    tile: &PixelRect,
    sample: PixelSample,
    s: &mut TileScratch,
    out: &mut Vec<Vec3>,
) -> RayCounts {
    let scene = tracer.scene;
    out.clear();
    out.resize(tile.pixel_count(), Vec3::ZERO);
    let mut counts = RayCounts { primary: s.start_tile(scene, tile, sample), ..RayCounts::default() };
    let secondary_rays = scene.features.reflection || scene.features.translucency;
    let gain = scene.split_gain;
    // A secondary ray costs itself and the shadow rays its hit queues.
    let ray_cost = 1 + shadow_rays_per_point(scene);
    for depth in 0..scene.max_depth {
        if s.rays.is_empty() {
            break;
        }
        let packing = if depth == 0 { packings.primary } else { packings.reflection };
        tracer.intersect(&s.rays, packing, &mut s.hits);
        let next = NextDepth {
            secondary: secondary_rays && depth + 1 < scene.max_depth,
            floor: split_floor(gain, depth + 1),
            ray_cost,
        };
        shade_hits(scene, s, next, out, &mut counts);
        queue_shadow_rays(scene, s, tile, depth, sample);
        trace_shadows(tracer, packings.shadow, s, out, &mut counts);
        if !s.pilots.is_empty() {
            area_rest(scene, s, out);
            trace_shadows(tracer, packings.shadow, s, out, &mut counts);
        }
        std::mem::swap(&mut s.rays, &mut s.next_rays);
        std::mem::swap(&mut s.paths, &mut s.next_paths);
        counts.reflection += s.rays.len() as u64;
    }
    // Terms of `f32::MAX` can still sum to ∞.
    for c in out.iter_mut() {
        *c = finite(*c);
    }
    counts
}

/// What decides whether a hit's secondary rays are traced at the next depth.
#[derive(Clone, Copy)]
struct NextDepth {
    /// The ray tree may grow (some material reflects or lets light through, and the next depth
    /// is within `maxdepth`).
    secondary: bool,
    /// The weight below which a ray of a translucent scene is dropped ([`split_floor`]).
    floor: f32,
    /// What a secondary ray costs its pixel's budget: itself and its hit's shadow rays.
    ray_cost: u64,
}

/// Shades the hits of `s.rays`: adds each hit's ambient and emission terms to its pixel, queues
/// its secondary rays within the pixel's budget in `s.next_rays`, and keeps the hits that lights
/// may reach in `s.surfaces`.
fn shade_hits(
    scene: &CompiledScene,
    s: &mut TileScratch,
    next: NextDepth,
    out: &mut [Vec3],
    counts: &mut RayCounts,
) {
    let features = scene.features;
    s.next_rays.clear();
    s.next_paths.clear();
    s.surfaces.clear();
    for ((ray, path), hit) in s.rays.iter().zip(&s.paths).zip(&s.hits) {
        if !hit.is_hit() {
            continue;
        }
        let surface = Surface::at(scene, ray, hit);
        let m = &scene.materials[surface.material as usize];
        let texel = scene.texel(hit.prim as usize, hit.u, hit.v);
        let (ambient, diffuse) = match texel {
            Some(k) => (m.ambient * k, m.diffuse * k),
            None => (m.ambient, m.diffuse),
        };
        let d = ray.dir.normalize();
        let sc = scatter(scene, &surface, d, path, next.secondary);
        out[path.pixel as usize] += sc.local * finite(ambient + m.emission);
        for (ray, path_next) in [sc.reflected, sc.transmitted].into_iter().flatten() {
            // Translucent surfaces split paths in two: the floor bounds the tree.
            if features.translucency && path_next.throughput.max_element() < next.floor {
                continue;
            }
            if !spend(&mut s.budget[path.pixel as usize], next.ray_cost, counts) {
                continue;
            }
            s.next_rays.push(ray);
            s.next_paths.push(path_next);
        }
        if features.shadows {
            s.surfaces.push(Lit { surface, d, pixel: path.pixel, weight: sc.local, diffuse });
        }
    }
}

/// Takes `cost` from a pixel's ray budget, or marks the pixel capped (budget 0, counted once in
/// `counts`) when the budget does not cover it; whether the ray may be traced.
#[inline]
fn spend(budget: &mut u32, cost: u64, counts: &mut RayCounts) -> bool {
    // Strictly below, so a budget spent by rays is never 0, the mark of a capped pixel.
    if u64::from(*budget) <= cost {
        if *budget != 0 {
            *budget = 0;
            counts.capped += 1;
        }
        return false;
    }
    *budget -= cost as u32;
    true
}

/// Which samples of an area light to take at a hit.
#[derive(Clone, Copy, PartialEq, Eq)]
enum AreaSamples {
    /// All `N` of the correlated multi-jittered pattern ([`AreaSampling::Fixed`]).
    All,
    /// The pilot cells of the pattern's grid ([`AreaSampling::Adaptive`], before the rest).
    Pilot,
    /// The cells that are not pilots.
    Rest,
}

/// Calls `f` with each sample of `light` at the hit `lit` and its light terms before visibility
/// (the sample's light divided by attenuation, and for an area light by its number of samples,
/// through [`light_term`]), in sample order; samples whose terms are zero are left out. A point
/// or directional light has one sample; an area light those of `which`, of the pattern `pattern`
/// ([`area_pattern`]). Every shadow ray the shader queues comes from here.
#[inline(always)]
fn for_each_light_sample(
    scene: &CompiledScene,
    light: &Light,
    lit: &Lit,
    pattern: u32,
    which: AreaSamples,
    mut f: impl FnMut(&light::LightSample, Vec3),
) {
    let m = &scene.materials[lit.surface.material as usize];
    match *light {
        Light::Area { center, radius, color, attenuation } => {
            let n = scene.area_samples;
            let inv_samples = 1.0 / n as f32;
            for k in 0..n {
                let xi = match which {
                    AreaSamples::All => light::cmj(k, n, pattern),
                    AreaSamples::Pilot | AreaSamples::Rest => {
                        if light::in_pilot(k, n) != (which == AreaSamples::Pilot) {
                            continue;
                        }
                        light::cmj_cell(k, n, pattern)
                    }
                };
                let ls = light::sample_area(center, radius, color, attenuation, lit.surface.p, xi);
                let c = light_term(lit, m, &ls, ls.radiance * inv_samples);
                if c != Vec3::ZERO {
                    f(&ls, c);
                }
            }
        }
        _ => {
            let ls = light::sample(light, lit.surface.p);
            let c = light_term(lit, m, &ls, ls.radiance);
            if c != Vec3::ZERO {
                f(&ls, c);
            }
        }
    }
}

/// Hits whose shadow rays are queued together toward every light in turn, where a scene's
/// lights are all points and directions and each pixel has at most one hit per depth (no
/// translucency): about one group of packets' worth of rays ([`GROUP`] × [`LANES`]) over the
/// lights. `None` elsewhere, where each light's rays are queued over the whole tile in turn.
///
/// Light by light over a 32×32 tile, a group of two lights' rays spans twice the pixels it does
/// this way: shadow rays of `rt bench`'s sets, ten alternated rounds in one process, median
/// copies-beast +4.9% and copies-ogre +6.1% (every round won), bumpy-1m and scene7 (one light)
/// unchanged (docs/performance-log.md, "Shadow rays in runs of hits").
pub fn shadow_run(scene: &CompiledScene) -> Option<usize> {
    let points = scene.lights.iter().all(|l| !matches!(l, Light::Area { .. }));
    (points && !scene.features.translucency).then(|| (GROUP * LANES / scene.lights.len().max(1)).max(1))
}

/// The hits of a tile of `hits` hits taken together toward every light in turn: [`shadow_run`],
/// or without runs all of them (light by light over the tile). At least 1. `rt bench` queues
/// its shadow rays in the same order.
pub fn shadow_run_of(scene: &CompiledScene, hits: usize) -> usize {
    shadow_run(scene).unwrap_or(hits).max(1)
}

/// Queues the shadow rays of every hit in `s.surfaces` toward every light: in runs of hits, each
/// run toward every light in turn ([`shadow_run`]), or else light by light, so that each light's
/// rays form a coherent run. Per pixel the contributions still arrive in light order (then sample
/// order). With adaptive area sampling an area light queues only its pilots, and each hit's run
/// of them is kept in `s.pilots`.
fn queue_shadow_rays(
    scene: &CompiledScene,
    s: &mut TileScratch,
    tile: &PixelRect,
    depth: u32,
    sample: PixelSample,
) {
    let translucency = scene.features.translucency;
    let adaptive = scene.settings.area_sampling == AreaSampling::Adaptive;
    s.shadow.clear();
    s.pilots.clear();
    let run = shadow_run_of(scene, s.surfaces.len());
    for (k, hits) in s.surfaces.chunks(run).enumerate() {
        for (index, light) in scene.lights.iter().enumerate() {
            let Light::Area { .. } = light else {
                for lit in hits {
                    for_each_light_sample(scene, light, lit, 0, AreaSamples::All, |ls, c| {
                        s.shadow.push(lit, ls, c, translucency);
                    });
                }
                continue;
            };
            let which = if adaptive { AreaSamples::Pilot } else { AreaSamples::All };
            for (at, lit) in (k * run..).zip(hits) {
                let pattern = area_pattern(tile, lit.pixel, index, depth, sample);
                let first = s.shadow.len() as u32;
                for_each_light_sample(scene, light, lit, pattern, which, |ls, c| {
                    s.shadow.push(lit, ls, c, translucency);
                });
                if adaptive {
                    let count = s.shadow.len() as u32 - first;
                    s.pilots.push(Pilot { lit: at as u32, light: index as u32, pattern, first, count });
                }
            }
        }
    }
}

/// The permutation of the area-light pattern of one pixel sample's hit at `depth` for light
/// `index`: a hash of the pixel, the light and the depth (and the pixel sample, when several).
#[inline]
fn area_pattern(tile: &PixelRect, pixel: u32, index: usize, depth: u32, sample: PixelSample) -> u32 {
    let (x, y) = (pixel % tile.width(), pixel / tile.width());
    let (px, py) = (tile.x0 + x, tile.y0 + y);
    if sample.count <= 1 {
        light::hash(&[px, py, index as u32, depth])
    } else {
        light::hash(&[px, py, index as u32, depth, sample.index])
    }
}

/// Traces the queued shadow rays (`s.shadow`) and adds what arrives to `out`; the visibility of
/// each stays in `s.blocked` or, with translucency, `s.transmitted`.
fn trace_shadows(
    tracer: &mut Tracer,
    packing: Packing,
    s: &mut TileScratch,
    out: &mut [Vec3],
    counts: &mut RayCounts,
) {
    if s.shadow.is_empty() {
        return;
    }
    counts.shadow += s.shadow.len() as u64;
    if tracer.scene.features.translucency {
        counts.shadow += transmittance(tracer, packing, s);
        for (&(pixel, c), &share) in s.shadow.paths.iter().zip(&s.transmitted) {
            if share > 0.0 {
                out[pixel as usize] += c * share;
            }
        }
    } else {
        tracer.occluded(&s.shadow.rays, packing, &mut s.blocked);
        for (&(pixel, c), &blocked) in s.shadow.paths.iter().zip(&s.blocked) {
            if !blocked {
                out[pixel as usize] += c;
            }
        }
    }
}

/// Adaptive area sampling ([`AreaSampling::Adaptive`]), after the pilots are traced: each
/// hit and area light whose pilot rays agree adds the other samples' terms with the pilot's
/// visibility, untraced; the others (a penumbra, or a pilot with no ray) queue the other samples'
/// shadow rays in place of the pilots'.
fn area_rest(scene: &CompiledScene, s: &mut TileScratch, out: &mut [Vec3]) {
    let translucency = scene.features.translucency;
    let visibility =
        |i: usize| if translucency { s.transmitted[i] } else { f32::from(u8::from(!s.blocked[i])) };
    // The pilot's common visibility, or None where the rest must be traced.
    s.agreed.clear();
    s.agreed.extend(s.pilots.iter().map(|p| {
        let (first, count) = (p.first as usize, p.count as usize);
        let v = (count > 0).then(|| visibility(first))?;
        (first + 1..first + count).all(|i| visibility(i) == v).then_some(v)
    }));
    s.shadow.clear();
    for (p, &agreed) in s.pilots.iter().zip(&s.agreed) {
        if agreed == Some(0.0) {
            continue;
        }
        let light = &scene.lights[p.light as usize];
        debug_assert!(matches!(light, Light::Area { .. }), "pilots are of area lights");
        let lit = &s.surfaces[p.lit as usize];
        for_each_light_sample(scene, light, lit, p.pattern, AreaSamples::Rest, |ls, c| match agreed {
            Some(v) => out[lit.pixel as usize] += c * v,
            None => s.shadow.push(lit, ls, c, translucency),
        });
    }
}

/// The course's light terms of one light sample at a hit, before visibility: `radiance` is the
/// sample's light divided by attenuation (and by the number of samples of an area light).
#[inline(always)]
fn light_term(lit: &Lit, m: &crate::scene::Material, ls: &light::LightSample, radiance: Vec3) -> Vec3 {
    let n_dot_l = lit.surface.n.dot(ls.l).max(0.0);
    let h = (ls.l - lit.d).normalize_or_zero();
    let n_dot_h = lit.surface.n.dot(h).max(0.0);
    let spec = if m.specular == Vec3::ZERO { 0.0 } else { n_dot_h.powf(m.shininess) };
    finite(finite(lit.weight * radiance) * finite(lit.diffuse * n_dot_l + m.specular * spec))
}

/// The share of light each of `s.shadow.rays` lets through, into `s.transmitted`: 1 for a free
/// segment, 0 for one blocked by an opaque surface, and the product of the translucencies of the
/// surfaces it crosses otherwise. Returns the number of continuation rays traced.
fn transmittance(tracer: &mut Tracer, packing: Packing, s: &mut TileScratch) -> u64 {
    let scene = tracer.scene;
    s.transmitted.clear();
    s.transmitted.resize(s.shadow.len(), 1.0);
    s.crossing.clear();
    s.crossing.extend(
        s.shadow.rays.iter().zip(&s.shadow.targets).enumerate().map(|(i, (r, t))| (i as u32, *r, *t)),
    );
    let mut extra = 0;
    for crossing in 0..=MAX_SHADOW_CROSSINGS {
        if s.crossing.is_empty() {
            break;
        }
        if crossing == MAX_SHADOW_CROSSINGS {
            for &(i, _, _) in &s.crossing {
                s.transmitted[i as usize] = 0.0;
            }
            break;
        }
        s.crossing_rays.clear();
        s.crossing_rays.extend(s.crossing.iter().map(|&(_, r, _)| r));
        if crossing > 0 {
            extra += s.crossing_rays.len() as u64;
        }
        tracer.intersect(&s.crossing_rays, packing, &mut s.hits);
        s.crossing_next.clear();
        for (&(i, ray, target), hit) in s.crossing.iter().zip(&s.hits) {
            if !hit.is_hit() {
                continue;
            }
            let surface = Surface::at(scene, &ray, hit);
            let t = scene.optics_of(surface.material).translucency;
            let share = &mut s.transmitted[i as usize];
            *share *= t;
            if *share == 0.0 {
                continue;
            }
            let origin = surface.offset_origin(ray.dir);
            let next = match target {
                Some(q) => Ray { origin, dir: q - origin, t_min: 0.0, t_max: light::SHADOW_END },
                None => Ray { origin, ..ray },
            };
            s.crossing_next.push((i, next, target));
        }
        std::mem::swap(&mut s.crossing, &mut s.crossing_next);
    }
    extra
}
