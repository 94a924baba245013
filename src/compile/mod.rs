//! [`SceneDesc`] → [`CompiledScene`]: world-space, flat, immutable arrays that the kernels only read.
//!
//! Transforms are applied here (vertices by `world_from_object`, normals by its inverse
//! transpose); spheres keep their transform as a map to the unit sphere, so that under a
//! non-uniform scale they are exact ellipsoids. Primitives are stored in BVH leaf order. The
//! triangles of `model`s follow the scene's own triangles in the input to the BVH build.
//!
//! What the format's extension adds (area lights, translucency, refraction, textures) is compiled
//! only for scenes that use it: [`Features`] says which, and its data is in `Option`s that are
//! `None` otherwise.

pub mod bvh;
pub mod camera;
pub mod instance;
pub mod settings;
pub mod soa;
mod validate;

pub use bvh::{BvhQuality, EMPTY_LANE, Node, NodeKind, WideNode};
pub use camera::Camera;
pub use instance::{Instances, Instancing};
pub use settings::{AreaSampling, Settings};
pub use soa::{Intersection, SphereSoa, TriangleSoa};

use crate::scene::{CameraDesc, DEFAULT_AREA_SAMPLES, LightDesc, Material, Optics, SceneDesc};
use crate::texture::Texture;
use glam::{Affine3A, DAffine3, DMat3, DMat4, DVec3, Mat3, Vec2, Vec3};
use instance::{Instance, Mesh, Placement};
use obvhs::aabb::Aabb;
use std::time::{Duration, Instant};

/// A light, world space, ready for shading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// `direction` is unit length and points toward the light.
    Directional { direction: Vec3, color: Vec3 },
    /// Attenuation is (constant, linear, quadratic) in the distance.
    Point { position: Vec3, color: Vec3, attenuation: Vec3 },
    /// A sphere of light (the extension's `area`), sampled for soft shadows; attenuation as for
    /// point lights, in the distance to each sample point.
    Area { center: Vec3, radius: f32, color: Vec3, attenuation: Vec3 },
}

/// Which kernels and streams a scene needs; the renderer runs nothing else.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Features {
    pub triangles: bool,
    pub spheres: bool,
    /// Some light exists and some material reflects it diffusely or specularly.
    pub shadows: bool,
    /// `maxdepth` > 1 and some material has a specular colour.
    pub reflection: bool,
    /// Some triangle interpolates vertex normals.
    pub vertex_normals: bool,
    /// Extension: some light is an `area` light (sampled shadow rays).
    pub area_lights: bool,
    /// Extension: some material lets light through (`translucency` > 0): secondary rays through
    /// surfaces, and shadow rays that pass translucent occluders.
    pub translucency: bool,
    /// Extension: some translucent material refracts (`dielectric` > 0).
    pub refraction: bool,
    /// Extension: some triangle is textured (`model`).
    pub textures: bool,
}

/// Identifies a primitive: triangles are `0..triangle_count`, spheres follow.
pub type PrimId = u32;

/// Marks a miss in hit records.
pub const NO_HIT: PrimId = u32::MAX;

/// Marks a triangle without a texture in [`Texturing::texture`].
pub const NO_TEXTURE: u32 = u32::MAX;

/// Shading data of textured triangles (by [`PrimId`], triangles only), apart from the
/// intersection arrays.
pub struct Texturing {
    /// Index into `textures`, or [`NO_TEXTURE`].
    pub texture: Vec<u32>,
    /// Texture coordinates of the three vertices.
    pub uv: Vec<[Vec2; 3]>,
    pub textures: Vec<Texture>,
}

impl Texturing {
    /// The texel colour at barycentrics (u, v) of triangle `prim`, if it is textured.
    #[inline]
    pub fn texel(&self, prim: usize, u: f32, v: f32) -> Option<Vec3> {
        let id = *self.texture.get(prim)?;
        if id == NO_TEXTURE {
            return None;
        }
        let [a, b, c] = self.uv[prim];
        Some(self.textures[id as usize].sample((1.0 - u - v) * a + u * b + v * c))
    }
}

/// The compiled scene: everything rendering reads, nothing it does not. Its fields are grouped
/// by who reads them.
pub struct CompiledScene {
    // What the traversal reads (trace/): the primitive arrays and the trees over them.
    /// The flattened triangles (render space): primitive ids `0..triangles.len()`.
    pub triangles: TriangleSoa,
    /// The instanced triangles (`model` meshes stored once): primitive ids
    /// `instances.range`, after the flattened triangles. Empty unless compiled with
    /// [`CompileOptions::instancing`].
    pub instances: Instances,
    pub spheres: SphereSoa,
    /// The binary BVH: the scalar oracle traverses it, and the wide tree is collapsed from it.
    pub nodes: Vec<Node>,
    /// Depth of the BVH, which bounds every traversal stack.
    pub bvh_depth: usize,
    /// The same tree collapsed to wide nodes, which the packet engine traverses (groups and
    /// single rays); empty when compiled with [`CompileOptions::skip_wide_tree`].
    pub wide: Vec<WideNode>,
    /// Depth of the wide tree.
    pub wide_depth: usize,
    /// A bounding sphere per object (by the object index stored in BVH leaves), only when
    /// `object_culling` is on (empty otherwise).
    pub objects: Vec<BoundingSphere>,
    /// Packets are tested against every object's bounding sphere before traversal and skip the
    /// leaves of objects they miss. Set from [`CompileOptions::object_culling`], and only when
    /// the scene has from 2 to 64 objects.
    pub object_culling: bool,
    /// The `f64` triangles of the reference engine, only when compiled with
    /// [`Settings::reference`] (`None` otherwise: the other engines pay nothing for it).
    pub reference: Option<soa::ReferenceGeometry>,

    // What shading reads (shade/, render/): image, camera, materials, lights, extensions.
    /// The world position of render space's origin: every position here (vertices, spheres,
    /// lights, the camera's eye, and so every ray) is `world − origin`, rounded once from `f64`.
    /// See [`render_origin`].
    pub origin: DVec3,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
    pub camera: Camera,
    /// Material of each flattened triangle, then of each sphere (by [`PrimId`], skipping the
    /// instanced triangles, whose material is their instance's): read through
    /// [`CompiledScene::material_of`].
    pub flat_material: Vec<u32>,
    pub materials: Vec<Material>,
    /// World-space vertex normals of each flattened triangle, only for scenes that use
    /// `trinormal` or meshes with normals (a triangle declared with `tri` gets its face normal
    /// three times); read through [`CompiledScene::vertex_normals_of`], which makes those of
    /// instanced triangles.
    pub vertex_normals: Option<Vec<[Vec3; 3]>>,
    /// `world_from_unit` of each sphere, `p = C + R·L⁻¹·u` (the inverse of the intersection map
    /// `u = L·(p − C)/R` of [`SphereSoa`]), for shading.
    pub sphere_world_from_unit: Vec<Affine3A>,
    pub lights: Vec<Light>,
    /// Extension: optics of each material (by material index), only if some is translucent.
    pub optics: Option<Vec<Optics>>,
    /// Extension: textures of model triangles, only if the scene has models (by [`PrimId`] of
    /// the flattened triangles; read through [`CompiledScene::texel`]).
    pub texturing: Option<Texturing>,
    /// Shadow samples per area light and shading point: [`Settings::area_samples`], else the
    /// scene's `areasamples`, else [`DEFAULT_AREA_SAMPLES`].
    pub area_samples: u32,
    pub features: Features,
    /// The most a split multiplies a path's weight by, summed over the two rays it spawns, in any
    /// channel: `max((1 − t)·S + t)` over the materials (`S` the largest specular channel where
    /// the scene reflects, `t` the translucency; reflectance and transmittance share `t` between
    /// the two rays), and at least 1; exactly 1 in scenes without translucency. Shading's floor on
    /// the weight of secondary rays grows with it (`shade::MIN_SPLIT_THROUGHPUT`).
    pub split_gain: f32,
    /// The pixel-changing settings the scene was compiled with (and, after
    /// [`CompiledScene::look_through`], the camera it now looks through).
    pub settings: Settings,

    // Statistics and messages (the summary line, --stats-json, the ray-cap warning).
    /// Source line of each flattened triangle, then of each sphere, for messages: read through
    /// [`CompiledScene::line_of`].
    pub flat_line: Vec<u32>,
    /// The preset the BVH was built with (never [`BvhQuality::Auto`]: the one it picked).
    pub bvh_quality: BvhQuality,
    /// Time of the whole compile, and of the BVH build (obvhs and flattening) within it.
    pub compile_time: Duration,
    pub bvh_build_time: Duration,
}

impl CompiledScene {
    /// Triangles, flattened and instanced: primitive ids `0..triangle_count()`.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len() + self.instances.triangle_count()
    }

    /// The render-space vertices of triangle `prim` (flattened or instanced): the one way to
    /// read a triangle back (shading, the bench, Embree and the oracle's brute force use it).
    #[inline]
    pub fn triangle_vertices(&self, prim: usize) -> [Vec3; 3] {
        if prim < self.triangles.len() {
            self.triangles.vertices(prim)
        } else {
            let (inst, j) = self.instances.locate(prim);
            self.instances.vertices(inst, j)
        }
    }

    /// Index into [`CompiledScene::flat_material`] and [`CompiledScene::flat_line`] of a
    /// primitive that is not instanced.
    #[inline]
    fn flat_index(&self, prim: usize) -> usize {
        if prim < self.triangles.len() { prim } else { prim - self.instances.triangle_count() }
    }

    /// The material of primitive `prim`.
    #[inline]
    pub fn material_of(&self, prim: usize) -> u32 {
        if self.instances.contains(prim) {
            self.instances.locate(prim).0.material
        } else {
            self.flat_material[self.flat_index(prim)]
        }
    }

    /// Whether primitive `a` comes before `b` when both are hit at the same `t`: the tie rule of
    /// closest hits. It depends on the primitives alone, not on the tree or on how they are
    /// numbered, so every tree over a scene (any preset, instanced or flattened) gives the same
    /// hit: triangles before spheres; then the earlier source line (one per `tri` or `sphere`,
    /// one per `model`); two triangles of one line by their render-space vertices (the bits of
    /// `v0, v1, v2`, in order); the primitive id only between triangles equal in all of these.
    /// Never true against [`NO_HIT`]. Called only on exact ties, which are rare.
    #[cold]
    #[inline(never)]
    pub fn wins_tie(&self, a: PrimId, b: PrimId) -> bool {
        if a == NO_HIT || b == NO_HIT {
            return false;
        }
        let n_tri = self.triangle_count();
        let (ta, tb) = ((a as usize) < n_tri, (b as usize) < n_tri);
        if ta != tb {
            return ta;
        }
        let (la, lb) = (self.line_of(a as usize), self.line_of(b as usize));
        if la != lb {
            return la < lb;
        }
        if ta {
            let key = |p: PrimId| self.triangle_vertices(p as usize).map(|v| v.to_array().map(f32::to_bits));
            let (ka, kb) = (key(a), key(b));
            if ka != kb {
                return ka < kb;
            }
        }
        a < b
    }

    /// The source line of primitive `prim`.
    pub fn line_of(&self, prim: usize) -> u32 {
        if self.instances.contains(prim) {
            self.instances.locate(prim).0.line
        } else {
            self.flat_line[self.flat_index(prim)]
        }
    }

    /// The render-space vertex normals of triangle `prim`, if the scene has vertex normals
    /// ([`Features::vertex_normals`]); for an instanced triangle, made as the flattened compile
    /// makes them (the mesh's normals by the instance's `normal_from_object`, normalized, or the
    /// face normal of a mesh without normals).
    #[inline]
    pub fn vertex_normals_of(&self, prim: usize) -> Option<[Vec3; 3]> {
        let normals = self.vertex_normals.as_ref()?;
        if prim < self.triangles.len() {
            return Some(normals[prim]);
        }
        let (inst, j) = self.instances.locate(prim);
        Some(match &self.instances.meshes[inst.mesh as usize].normals {
            Some(n) => n[j].map(|v| (inst.normal_from_object * v).normalize_or_zero()),
            None => {
                let p = self.instances.vertices(inst, j);
                [(p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero(); 3]
            }
        })
    }

    /// The texel colour at barycentrics (u, v) of triangle `prim`, if it is textured.
    #[inline]
    pub fn texel(&self, prim: usize, u: f32, v: f32) -> Option<Vec3> {
        let tx = self.texturing.as_ref()?;
        if prim < self.triangles.len() {
            return tx.texel(prim, u, v);
        }
        if !self.instances.contains(prim) {
            return None;
        }
        let (inst, j) = self.instances.locate(prim);
        if inst.texture == NO_TEXTURE {
            return None;
        }
        let [a, b, c] = match &self.instances.meshes[inst.mesh as usize].uv {
            Some(uv) => uv[j],
            None => [Vec2::ZERO; 3],
        };
        Some(tx.textures[inst.texture as usize].sample((1.0 - u - v) * a + u * b + v * c))
    }

    pub fn sphere_count(&self) -> usize {
        self.spheres.len()
    }

    pub fn primitive_count(&self) -> usize {
        self.triangle_count() + self.sphere_count()
    }

    /// The optics of a material: opaque unless the scene has translucent materials.
    #[inline]
    pub fn optics_of(&self, material: u32) -> Optics {
        match &self.optics {
            Some(o) => o[material as usize],
            None => Optics::default(),
        }
    }

    /// Looks through another camera of the same scene (`--all-cameras` renders each camera
    /// position from one compiled scene); [`CompiledScene::settings`] records it.
    pub fn look_through(&mut self, camera: CameraDesc) {
        self.camera = Camera::new(&camera, self.width, self.height).moved_by(self.origin);
        self.settings.camera = Some(camera);
    }

    /// Bytes of the arrays the traversal reads (nodes and intersection data).
    pub fn trace_bytes(&self) -> usize {
        self.nodes.len() * size_of::<Node>()
            + self.wide.len() * size_of::<WideNode>()
            + self.triangles.bytes()
            + self.instances.bytes()
            + self.spheres.bytes()
    }
}

/// Options of the compiler.
#[derive(Clone, Copy, Debug, Default)]
pub struct CompileOptions {
    pub bvh_quality: BvhQuality,
    /// Test each packet against every object's bounding sphere first and skip the leaves of the
    /// objects it misses (see [`CompiledScene::object_culling`]).
    pub object_culling: bool,
    /// Everything that changes pixels: the triangle test, area-light samples, the camera.
    pub settings: Settings,
    /// Leave out the wide tree ([`CompiledScene::wide`] stays empty): only the packet engine
    /// reads it. The renderer sets this for the scalar and reference engines.
    pub skip_wide_tree: bool,
    /// Threads of the BVH build; 0 means one per core.
    pub threads: usize,
    /// The rays the render will trace, which [`BvhQuality::Auto`] picks the preset from; `None`:
    /// [`expected_rays`] of the scene's whole image from its camera.
    pub expected_rays: Option<u64>,
    /// Which `model` lines are compiled as instances of a shared mesh ([`instance`]); the
    /// reference engine ([`Settings::reference`]) always flattens them.
    pub instancing: Instancing,
}

/// Shadow samples per area light: the setting, else the scene's `areasamples`, else
/// [`DEFAULT_AREA_SAMPLES`].
fn area_samples(desc: &SceneDesc, settings: &Settings) -> u32 {
    settings.area_samples.or(desc.area_samples.map(|(n, _)| n)).unwrap_or(DEFAULT_AREA_SAMPLES)
}

/// An upper bound on the rays a render of `pixels` pixels traces, known before the build:
/// `pixels × spp × (1 + shadow rays per shading point) × depth`, where a shading point queues
/// one shadow ray per point or directional light and `area_samples` per area light (none when
/// nothing is lit), and the depth is `maxdepth` when some material reflects or lets light
/// through, else 1. Rays that miss or stop early make the real count lower.
pub fn expected_rays(desc: &SceneDesc, settings: &Settings, pixels: u64) -> u64 {
    let lit = desc.materials.iter().any(|m| m.diffuse != Vec3::ZERO || m.specular != Vec3::ZERO);
    let area_samples = area_samples(desc, settings);
    let shadow = if lit {
        (desc.lights.len() as u64)
            .saturating_add((desc.area_lights.len() as u64).saturating_mul(u64::from(area_samples)))
    } else {
        0
    };
    let secondary =
        desc.materials.iter().any(|m| m.specular != Vec3::ZERO) || desc.optics.iter().any(|o| !o.is_opaque());
    let depth = if secondary { u64::from(desc.max_depth.max(1)) } else { 1 };
    pixels
        .saturating_mul(u64::from(settings.spp.max(1)))
        .saturating_mul(shadow.saturating_add(1))
        .saturating_mul(depth)
}

/// A sphere that holds every primitive of one object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundingSphere {
    pub center: Vec3,
    pub radius: f32,
}

/// One bounding sphere per object: centred on the object's bounding box, with the radius of its
/// farthest vertex (triangles) or box corner (spheres), widened by a relative 1e-5. `objects`
/// gives the object of each triangle of `tris`, then of each sphere of `sphere_bounds`.
fn bounding_spheres(
    count: usize,
    objects: &[u32],
    tris: &TriangleSoa,
    sphere_bounds: &[Aabb],
) -> Vec<BoundingSphere> {
    let mut boxes = vec![Aabb::INVALID; count];
    let n_tri = tris.len();
    let corners = |b: &Aabb| [Vec3::from(b.min), Vec3::from(b.max)];
    for (i, &o) in objects.iter().enumerate() {
        let b = &mut boxes[o as usize];
        if i < n_tri {
            for v in tris.vertices(i) {
                b.extend(v.into());
            }
        } else {
            *b = b.union(&sphere_bounds[i - n_tri]);
        }
    }
    let mut spheres: Vec<BoundingSphere> = boxes
        .iter()
        .map(|b| BoundingSphere { center: ((Vec3::from(b.min) + Vec3::from(b.max)) * 0.5), radius: 0.0 })
        .collect();
    for (i, &o) in objects.iter().enumerate() {
        let s = &mut spheres[o as usize];
        let far = if i < n_tri {
            tris.vertices(i).iter().map(|v| v.distance(s.center)).fold(0.0, f32::max)
        } else {
            let [lo, hi] = corners(&sphere_bounds[i - n_tri]);
            (lo - s.center).abs().max((hi - s.center).abs()).length()
        };
        s.radius = s.radius.max(far);
    }
    for s in &mut spheres {
        s.radius = s.radius * (1.0 + 1e-5) + 1e-5 * s.center.abs().max_element();
    }
    spheres
}

/// The triangles of a scene in input order (the scene's own, then each model's), world space,
/// computed on demand: the compiler reads them twice (for the bounds the BVH is built over, then
/// in leaf order) rather than keep a third copy of every vertex.
struct WorldTriangles<'a> {
    desc: &'a SceneDesc,
    /// `render_from_object` of each transform (world − origin, in f64), shared with the spheres
    /// ([`WorldSpheres`]) and the reference engine's vertices.
    render_from_object: Vec<DAffine3>,
    /// How each transform places a point: the same result as `render_from_object` in `f64`
    /// rounded once, by the cheapest exact means.
    placement: Vec<Placement>,
    /// The models that are flattened (indices into the scene's models), in order.
    flat_models: Vec<usize>,
    /// World-space positions of each flattened model's mesh.
    model_positions: Vec<Vec<Vec3>>,
    /// Index of each flattened model's first triangle, then the number of triangles.
    model_start: Vec<usize>,
}

impl<'a> WorldTriangles<'a> {
    /// The scene's own triangles and those of the models that `instanced` does not mark.
    fn new(desc: &'a SceneDesc, render_from_object: Vec<DAffine3>, instanced: &[bool]) -> Self {
        let placement = render_from_object.iter().map(Placement::of).collect();
        let flat_models: Vec<usize> = (0..desc.models.len()).filter(|&k| !instanced[k]).collect();
        let mut world = WorldTriangles {
            desc,
            render_from_object,
            placement,
            flat_models,
            model_positions: Vec::new(),
            model_start: Vec::new(),
        };
        world.model_positions = world
            .flat_models
            .iter()
            .map(|&k| {
                let model = &desc.models[k];
                let positions = &desc.meshes[model.mesh as usize].positions;
                positions.iter().map(|&p| world.place(model.transform, p)).collect()
            })
            .collect();
        let mut model_start = vec![desc.triangles.len()];
        for &k in &world.flat_models {
            let last = *model_start.last().expect("starts with the scene's own triangles");
            model_start.push(last + desc.meshes[desc.models[k].mesh as usize].triangles.len());
        }
        world.model_start = model_start;
        world
    }

    /// Object-space point `p` under transform `k`, in render space, rounded once from `f64`.
    #[inline]
    fn place(&self, k: u32, p: Vec3) -> Vec3 {
        self.placement[k as usize].place(p)
    }

    fn len(&self) -> usize {
        *self.model_start.last().expect("never empty")
    }

    /// The model (index into the scene's models) and the mesh triangle of triangle `i`, if it
    /// is a model's.
    #[inline]
    fn model_of(&self, i: usize) -> Option<(usize, usize)> {
        self.flat_model_of(i).map(|(f, j)| (self.flat_models[f], j))
    }

    /// The index into `flat_models` and the mesh triangle of triangle `i`, if it is a model's.
    #[inline]
    fn flat_model_of(&self, i: usize) -> Option<(usize, usize)> {
        if i < self.model_start[0] {
            return None;
        }
        let f = self.model_start.partition_point(|&s| s <= i) - 1;
        Some((f, i - self.model_start[f]))
    }

    /// Prefetches what [`WorldTriangles::vertices`] reads of scene triangle `i`: its
    /// description, or with `corners` its three vertices (the description must be in the cache
    /// by then, or this waits for it); nothing for a model's triangle.
    #[inline]
    fn prefetch(&self, i: usize, corners: bool) {
        let desc = self.desc;
        if i >= self.model_start[0] {
            return;
        }
        let t = &desc.triangles[i];
        if !corners {
            crate::simd::prefetch(t);
            return;
        }
        for c in t.corners {
            if t.smooth {
                crate::simd::prefetch(&desc.vertex_normals[c as usize]);
            } else {
                crate::simd::prefetch(&desc.vertices[c as usize]);
            }
        }
    }

    /// The vertices of triangle `i` in render space (world − origin).
    #[inline]
    fn vertices(&self, i: usize) -> [Vec3; 3] {
        let desc = self.desc;
        match self.flat_model_of(i) {
            None => {
                let t = &desc.triangles[i];
                desc.triangle_vertices(t).map(|p| self.place(t.transform, p))
            }
            Some((f, j)) => {
                let mesh = &desc.meshes[desc.models[self.flat_models[f]].mesh as usize];
                mesh.triangles[j].map(|v| self.model_positions[f][v as usize])
            }
        }
    }

    /// The vertices of triangle `i` in render space as the `f64` products (before the rounding
    /// that [`WorldTriangles::vertices`] applies).
    fn vertices_f64(&self, i: usize) -> [glam::DVec3; 3] {
        let desc = self.desc;
        let (k, p) = match self.model_of(i) {
            None => {
                let t = &desc.triangles[i];
                (t.transform, desc.triangle_vertices(t))
            }
            Some((k, j)) => {
                let model = &desc.models[k];
                let mesh = &desc.meshes[model.mesh as usize];
                (model.transform, mesh.triangles[j].map(|v| mesh.positions[v as usize]))
            }
        };
        let m = &self.render_from_object[k as usize];
        p.map(|p| m.transform_point3(p.as_dvec3()))
    }
}

/// Triangles per task when [`render_origin`] boxes them.
const ORIGIN_CHUNK: usize = 1 << 14;

/// The world position of render space's origin. `E` is the largest extent of the box around the
/// geometry, the lights' positions and the eye, `G = 2^⌈log₂ E⌉`. A scene whose box lies within
/// `2G` of the world origin on every axis (every course scene) keeps the origin 0: its world
/// coordinates are already that small, and none changes. Any other gets the camera's eye rounded
/// to a multiple of `G`: every stored coordinate is then less than `E + G/2 < 2G` from 0, so the
/// scene keeps the precision of its size wherever it sits (pbrt-v4 renders in camera-world space
/// for the same reason), and a move by a multiple of `G` moves the origin by exactly as much.
pub fn render_origin(desc: &SceneDesc, eye: DVec3) -> DVec3 {
    use rayon::prelude::*;
    // Object-space boxes per transform, then their corners in world space, in f64. Runs of
    // triangles under one transform, and each mesh, are boxed on the workers (a box is the same
    // in any order: min and max are exact).
    let mut boxes = vec![(Vec3::INFINITY, Vec3::NEG_INFINITY); desc.transforms.len()];
    let mut add = |k: u32, lo: Vec3, hi: Vec3| {
        let b = &mut boxes[k as usize];
        *b = (b.0.min(lo), b.1.max(hi));
    };
    let runs: Vec<(u32, Vec3, Vec3)> = desc
        .triangles
        .par_chunks(ORIGIN_CHUNK)
        .flat_map_iter(|chunk| {
            let mut runs: Vec<(u32, Vec3, Vec3)> = Vec::new();
            for t in chunk {
                let [a, b, c] = desc.triangle_vertices(t);
                let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
                match runs.last_mut() {
                    Some(run) if run.0 == t.transform => *run = (run.0, run.1.min(lo), run.2.max(hi)),
                    _ => runs.push((t.transform, lo, hi)),
                }
            }
            runs
        })
        .collect();
    for (k, lo, hi) in runs {
        add(k, lo, hi);
    }
    let mesh_boxes: Vec<(Vec3, Vec3)> = desc
        .meshes
        .par_iter()
        .map(|m| {
            m.positions
                .iter()
                .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
        })
        .collect();
    for m in &desc.models {
        let (lo, hi) = mesh_boxes[m.mesh as usize];
        add(m.transform, lo, hi);
    }
    for s in &desc.spheres {
        add(s.transform, s.center - Vec3::splat(s.radius), s.center + Vec3::splat(s.radius));
    }
    let (mut lo, mut hi) = (eye, eye);
    let mut extend = |p: DVec3| {
        lo = lo.min(p);
        hi = hi.max(p);
    };
    for (m, (blo, bhi)) in desc.transforms.iter().zip(&boxes) {
        if blo.x <= bhi.x {
            for k in 0..8 {
                let pick = |bit: usize, a: f32, b: f32| f64::from(if k & bit == 0 { a } else { b });
                let corner = DVec3::new(pick(1, blo.x, bhi.x), pick(2, blo.y, bhi.y), pick(4, blo.z, bhi.z));
                extend(m.transform_point3(corner));
            }
        }
    }
    for l in &desc.lights {
        if let LightDesc::Point { position, .. } = l {
            extend(*position);
        }
    }
    for a in &desc.area_lights {
        extend(a.center);
    }
    let extent = (hi - lo).max_element();
    if !(extent > 0.0 && extent.is_finite()) {
        return DVec3::ZERO;
    }
    let g = 2f64.powi(extent.log2().ceil() as i32);
    if lo.abs().max(hi.abs()).max_element() <= 2.0 * g {
        // World coordinates are already within the bound a moved origin would give.
        return DVec3::ZERO;
    }
    let origin = (eye / g).round() * g;
    if origin.is_finite() { origin } else { DVec3::ZERO }
}

/// Compiles a parsed scene: the camera and render space, the world-space primitives and their
/// bounds, the BVH over them, every array in leaf order, the lights, and the features that say
/// which kernels run.
pub fn compile(desc: &SceneDesc, options: &CompileOptions) -> CompiledScene {
    let start = Instant::now();
    // Every stage runs on this pool, the build and the widen included (`bvh::pool` hands them
    // no pool of their own when they are already on one of their size).
    let pool = bvh::pool(options.threads);
    bvh::install(pool.as_ref(), || compile_on_workers(desc, options, start))
}

/// [`compile`] on the current rayon pool's workers.
fn compile_on_workers(desc: &SceneDesc, options: &CompileOptions, start: Instant) -> CompiledScene {
    let settings = options.settings;
    let (origin, camera) = camera_and_origin(desc, &settings);
    let render_from_object: Vec<DAffine3> =
        desc.transforms.iter().map(|m| DAffine3::from_mat4(DMat4::from_translation(-origin) * *m)).collect();
    let rays = options.expected_rays.unwrap_or_else(|| {
        expected_rays(desc, &options.settings, u64::from(desc.width) * u64::from(desc.height))
    });
    let quality = options.bvh_quality.resolve(rays, desc.primitive_count());
    // The meshes that are instanced are built first: the top tree holds their instances' boxes.
    let bvh_start = Instant::now();
    let mut instanced = instance::choose(desc, options.instancing, settings.reference, &render_from_object);
    let (meshes, placed) = if instanced.contains(&true) {
        instance::build(desc, &mut instanced, &render_from_object, quality, options.threads)
    } else {
        (Vec::new(), Vec::new())
    };
    let mesh_build_time = bvh_start.elapsed();
    let world = WorldTriangles::new(desc, render_from_object, &instanced);
    let world_spheres = WorldSpheres::new(desc, &world);
    // Leaves are split by object only when culling uses it: the split costs nodes (a leaf per
    // sphere in scene5) and buys nothing otherwise. Instanced scenes do not cull by object.
    let object_culling =
        options.object_culling && placed.is_empty() && (2..=64).contains(&desc.objects.len());
    let instance_boxes: Vec<Aabb> = placed.iter().map(|p| p.1).collect();
    let mut tree = build_tree(options, &world, &world_spheres, &instance_boxes, object_culling, quality);
    tree.build_time += mesh_build_time;
    let instances = number_instances(meshes, placed, world.len(), options.object_culling);
    let leaves = LeafArrays::gather(desc, &world, &world_spheres, &tree.flat, &settings);
    let reference = settings.reference.then(|| reference_geometry(&world, &tree.flat.triangle_order));
    let objects = if object_culling {
        object_bounds(desc, &world, &world_spheres, &tree.flat, &leaves.triangles)
    } else {
        Vec::new()
    };
    let lights = lights(desc, origin);
    let features = features(desc, &leaves, !instances.is_empty(), &lights);
    let optics = features.translucency.then(|| desc.optics.clone());
    let split_gain = split_gain(&features, &desc.materials, optics.as_deref());
    let bvh_depth = tree.flat.depth;
    let scene = CompiledScene {
        origin,
        width: desc.width,
        height: desc.height,
        max_depth: desc.max_depth,
        camera,
        triangles: leaves.triangles,
        instances,
        spheres: leaves.spheres,
        flat_material: leaves.material,
        materials: desc.materials.clone(),
        vertex_normals: leaves.vertex_normals,
        sphere_world_from_unit: leaves.sphere_world_from_unit,
        lights,
        optics,
        split_gain,
        texturing: leaves.texturing,
        area_samples: area_samples(desc, &settings),
        settings,
        nodes: tree.flat.nodes,
        wide: tree.wide,
        wide_depth: tree.wide_depth,
        object_culling,
        objects,
        reference,
        bvh_depth,
        features,
        flat_line: leaves.line,
        bvh_quality: tree.quality,
        compile_time: start.elapsed(),
        bvh_build_time: tree.build_time,
    };
    #[cfg(debug_assertions)]
    if let Err(e) = scene.validate() {
        panic!("compile built a broken BVH: {e}");
    }
    scene
}

/// The render origin (see [`render_origin`]) and the camera that the settings or the scene
/// name, in render space.
fn camera_and_origin(desc: &SceneDesc, settings: &Settings) -> (DVec3, Camera) {
    let camera_desc = settings.camera.unwrap_or(desc.camera);
    let origin = render_origin(desc, camera_desc.eye.as_dvec3());
    let camera = Camera::new(&camera_desc, desc.width, desc.height).moved_by(origin);
    (origin, camera)
}

/// How many triangles ahead the leaf-order gathers of the compile prefetch a scene triangle's
/// description (and half as many its vertices). copies-beast's blocks of eight, timed in a
/// scratch build in a slow spell (five runs each, two threads): 40–50 ms without, 31–33 ms at 16,
/// 16–29 ms at 32; bumpy-1m 34–48, 16–30 and 15–27 ms (docs/performance-log.md).
const GATHER_AHEAD: usize = 32;

/// The scene's spheres in render space, in input order.
struct WorldSpheres {
    /// `world_from_unit` of each sphere: centre, map and radius composed in `f64`, rounded once
    /// when the kernels' form is made from it.
    unit_maps: Vec<glam::DAffine3>,
    /// World bounds of each sphere, from the rows of `world_from_unit`, rounded outward.
    bounds: Vec<Aabb>,
}

impl WorldSpheres {
    fn new(desc: &SceneDesc, world: &WorldTriangles) -> Self {
        let mut unit_maps = Vec::with_capacity(desc.spheres.len());
        let mut bounds = Vec::with_capacity(desc.spheres.len());
        for s in &desc.spheres {
            let world_from_unit = world.render_from_object[s.transform as usize]
                * DAffine3::from_translation(s.center.as_dvec3())
                * DAffine3::from_scale(DVec3::splat(f64::from(s.radius)));
            let lin = world_from_unit.matrix3;
            let half = glam::DVec3::new(lin.row(0).length(), lin.row(1).length(), lin.row(2).length());
            let centre = world_from_unit.translation;
            let (lo, hi) = ((centre - half).as_vec3(), (centre + half).as_vec3());
            let (lo, hi) = (lo.to_array().map(f32::next_down), hi.to_array().map(f32::next_up));
            bounds.push(Aabb::new(Vec3::from(lo).into(), Vec3::from(hi).into()));
            unit_maps.push(world_from_unit);
        }
        WorldSpheres { unit_maps, bounds }
    }
}

/// The object of primitive `i` in input order (the triangles of `world`, then the spheres).
fn object_of(desc: &SceneDesc, world: &WorldTriangles, i: usize) -> u32 {
    let n_tri = world.len();
    if i >= n_tri {
        return desc.spheres[i - n_tri].object;
    }
    match world.model_of(i) {
        None => desc.triangles[i].object,
        Some((k, _)) => desc.models[k].object,
    }
}

/// The BVH over every primitive, binary and wide, with the preset it was built with.
struct Tree {
    flat: bvh::Flattened,
    wide: Vec<WideNode>,
    wide_depth: usize,
    quality: BvhQuality,
    /// obvhs's build, flattening and widening.
    build_time: Duration,
}

/// The `f64` triangles of the reference engine, in leaf order.
fn reference_geometry(world: &WorldTriangles, order: &[u32]) -> soa::ReferenceGeometry {
    soa::ReferenceGeometry { triangles: order.iter().map(|&i| world.vertices_f64(i as usize)).collect() }
}

/// Builds the tree over the bounds of every triangle, then every sphere, with the preset that
/// [`BvhQuality::resolve`] picks for the rays the render will trace. With `object_culling`,
/// leaves hold one object each.
///
/// With instances (their boxes `instances`), the tree is built over the flattened triangles,
/// then the instances, then the spheres; each instance gets a leaf of its own (by giving it an
/// object of its own), which [`split_instances`] turns into an instance leaf.
fn build_tree(
    options: &CompileOptions,
    world: &WorldTriangles,
    spheres: &WorldSpheres,
    instances: &[Aabb],
    object_culling: bool,
    quality: BvhQuality,
) -> Tree {
    let desc = world.desc;
    let n_flat = world.len();
    let n_tri = n_flat + instances.len();
    let count = n_tri + spheres.bounds.len();
    let bound = |i: usize| {
        if i < n_flat {
            Aabb::from_points(&world.vertices(i).map(Into::into))
        } else if i < n_tri {
            instances[i - n_flat]
        } else {
            spheres.bounds[i - n_tri]
        }
    };
    let leaf_objects: Vec<u32> = if object_culling {
        (0..count).map(|i| object_of(desc, world, i)).collect()
    } else if !instances.is_empty() {
        (0..count).map(|i| if (n_flat..n_tri).contains(&i) { (i - n_flat + 1) as u32 } else { 0 }).collect()
    } else {
        Vec::new()
    };
    let bvh_start = Instant::now();
    let mut flat = bvh::build(count, &bound, n_tri, &leaf_objects, quality, options.threads);
    if !instances.is_empty() {
        split_instances(&mut flat, n_flat);
    }
    let (wide, wide_depth) =
        if options.skip_wide_tree { (Vec::new(), 0) } else { bvh::widen_on(&flat.nodes, options.threads) };
    Tree { flat, wide, wide_depth, quality, build_time: bvh_start.elapsed() }
}

/// Turns the triangle leaves of a tree built over `n_flat` triangles followed by instances (one
/// per leaf) into instance leaves, and renumbers the triangle leaves and the triangle order over
/// the flattened triangles alone.
fn split_instances(flat: &mut bvh::Flattened, n_flat: usize) {
    let order = std::mem::take(&mut flat.triangle_order);
    // Position of each leaf-order entry among the flattened triangles alone.
    let mut position = Vec::with_capacity(order.len());
    for &i in &order {
        position.push(flat.triangle_order.len() as u32);
        if (i as usize) < n_flat {
            flat.triangle_order.push(i);
        }
    }
    for node in &mut flat.nodes {
        if let NodeKind::Triangles { first, count } = node.kind() {
            if count == 0 {
                continue;
            }
            let i = order[first as usize] as usize;
            if i < n_flat {
                node.set_first(position[first as usize]);
            } else {
                assert_eq!(count, 1, "an instance has a leaf of its own");
                node.set_instance((i - n_flat) as u32);
            }
        }
    }
}

/// The instances with their primitive ids, numbered after the `n_flat` flattened triangles;
/// `culling` (`--object-culling`) turns on their sphere test when there are any.
fn number_instances(
    meshes: Vec<Mesh>,
    placed: Vec<(Instance, Aabb)>,
    n_flat: usize,
    culling: bool,
) -> Instances {
    let mut next = n_flat as u32;
    let list: Vec<Instance> = placed
        .into_iter()
        .map(|(mut inst, _)| {
            inst.first = next;
            next += meshes[inst.mesh as usize].triangles.len() as u32;
            inst
        })
        .collect();
    let culling = culling && !list.is_empty();
    Instances { meshes, list, range: n_flat as u32..next, culling }
}

/// Every per-primitive array, in BVH leaf order: the intersection data the kernels read and the
/// shading data beside it.
struct LeafArrays {
    triangles: TriangleSoa,
    spheres: SphereSoa,
    sphere_world_from_unit: Vec<Affine3A>,
    /// By [`PrimId`]: triangles, then spheres.
    material: Vec<u32>,
    line: Vec<u32>,
    vertex_normals: Option<Vec<[Vec3; 3]>>,
    texturing: Option<Texturing>,
}

impl LeafArrays {
    /// Gathers the triangles, then the spheres, in the order of the tree's leaves.
    fn gather(
        desc: &SceneDesc,
        world: &WorldTriangles,
        world_spheres: &WorldSpheres,
        flat: &bvh::Flattened,
        settings: &Settings,
    ) -> Self {
        let n_tri = world.len();
        let smooth = desc.triangles.iter().any(|t| t.smooth)
            || desc.models.iter().any(|m| desc.meshes[m.mesh as usize].normals.is_some());
        let textured = !desc.models.is_empty();
        let triangles = TriangleSoa::with_capacity(0, settings.intersection);
        let material = Vec::with_capacity(n_tri + desc.spheres.len());
        let mut leaves = LeafArrays {
            triangles,
            spheres: SphereSoa::default(),
            sphere_world_from_unit: Vec::with_capacity(desc.spheres.len()),
            line: Vec::with_capacity(material.capacity()),
            material,
            vertex_normals: smooth.then(|| Vec::with_capacity(n_tri)),
            texturing: textured.then(|| Texturing {
                texture: Vec::with_capacity(n_tri),
                uv: Vec::with_capacity(n_tri),
                textures: desc.textures.clone(),
            }),
        };
        leaves.push_triangles(desc, world, &flat.triangle_order);
        leaves.push_spheres(desc, world_spheres, &flat.sphere_order);
        leaves
    }

    /// The triangles of `order` (indices into `world`): vertices, material, source line, and the
    /// vertex normals and texture coordinates the scene uses. Each array is filled on the
    /// workers, in place and in order.
    fn push_triangles(&mut self, desc: &SceneDesc, world: &WorldTriangles, order: &[u32]) {
        use rayon::prelude::*;
        let normal_from_object: Vec<Mat3> =
            desc.transforms.iter().map(|m| DMat3::from_mat4(*m).inverse().transpose().as_mat3()).collect();
        // Leaf order reads the scene's triangles and vertices out of input order: the
        // description of the triangle `GATHER_AHEAD` places on, and the vertices of the one half
        // as far, are prefetched.
        let ahead = |k: usize, corners: bool| {
            let at = if corners { k + GATHER_AHEAD / 2 } else { k + GATHER_AHEAD };
            if let Some(&i) = order.get(at) {
                world.prefetch(i as usize, corners);
            }
        };
        self.triangles = TriangleSoa::from_fn(order.len(), self.triangles.mode, |k| {
            ahead(k, false);
            ahead(k, true);
            world.vertices(order[k] as usize)
        });
        // (material, line) of each triangle.
        let source = |i: u32| match world.model_of(i as usize) {
            None => (desc.triangles[i as usize].material, desc.triangles[i as usize].line),
            Some((k, _)) => (desc.models[k].material, desc.models[k].line),
        };
        // Both in one pass: each triangle's description is read once more, out of input order
        // (two passes took 16–21 ms for copies-beast's 969k triangles on two threads in a slow
        // spell of the machine, one pass 9.5–11 ms).
        order
            .par_iter()
            .enumerate()
            .map(|(k, &i)| {
                ahead(k, false);
                source(i)
            })
            .unzip_into_vecs(&mut self.material, &mut self.line);
        if let Some(n) = self.vertex_normals.as_mut() {
            n.par_extend(order.par_iter().map(|&i| {
                let i = i as usize;
                let face = || {
                    let p = world.vertices(i);
                    [(p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero(); 3]
                };
                match world.model_of(i) {
                    None => {
                        let t = &desc.triangles[i];
                        let nm = &normal_from_object[t.transform as usize];
                        match desc.triangle_normals(t) {
                            Some(vn) => vn.map(|v| (*nm * v).normalize_or_zero()),
                            None => face(),
                        }
                    }
                    Some((k, j)) => {
                        let model = &desc.models[k];
                        let mesh = &desc.meshes[model.mesh as usize];
                        let nm = &normal_from_object[model.transform as usize];
                        match &mesh.normals {
                            Some(vn) => mesh.triangles[j].map(|v| (*nm * vn[v as usize]).normalize_or_zero()),
                            None => face(),
                        }
                    }
                }
            }));
        }
        if let Some(tx) = self.texturing.as_mut() {
            let texturing = |i: u32| match world.model_of(i as usize) {
                None => (NO_TEXTURE, [Vec2::ZERO; 3]),
                Some((k, j)) => {
                    let model = &desc.models[k];
                    let mesh = &desc.meshes[model.mesh as usize];
                    let uv = match &mesh.uvs {
                        Some(uv) => mesh.triangles[j].map(|v| uv[v as usize]),
                        None => [Vec2::ZERO; 3],
                    };
                    (model.texture, uv)
                }
            };
            tx.texture.par_extend(order.par_iter().map(|&i| texturing(i).0));
            tx.uv.par_extend(order.par_iter().map(|&i| texturing(i).1));
        }
    }

    /// The spheres of `order` (indices into the scene's spheres): the exact intersection form,
    /// its `world_from_unit` for shading, material and source line.
    fn push_spheres(&mut self, desc: &SceneDesc, world_spheres: &WorldSpheres, order: &[u32]) {
        for &i in order {
            let i = i as usize;
            let e = soa::SphereExact::from_world_from_unit(world_spheres.unit_maps[i]);
            self.spheres.push(e);
            self.sphere_world_from_unit.push(e.world_from_unit());
            self.material.push(desc.spheres[i].material);
            self.line.push(desc.spheres[i].line);
        }
    }
}

/// A bounding sphere per object, for culling, over the primitives in leaf order (`triangles` is
/// already in that order).
fn object_bounds(
    desc: &SceneDesc,
    world: &WorldTriangles,
    world_spheres: &WorldSpheres,
    flat: &bvh::Flattened,
    triangles: &TriangleSoa,
) -> Vec<BoundingSphere> {
    let leaf_order_objects: Vec<u32> = flat
        .triangle_order
        .iter()
        .map(|&i| object_of(desc, world, i as usize))
        .chain(flat.sphere_order.iter().map(|&i| desc.spheres[i as usize].object))
        .collect();
    let leaf_sphere_bounds: Vec<Aabb> =
        flat.sphere_order.iter().map(|&i| world_spheres.bounds[i as usize]).collect();
    bounding_spheres(desc.objects.len(), &leaf_order_objects, triangles, &leaf_sphere_bounds)
}

/// The scene's lights in render space: point and directional lights in the scene's order, then
/// the area lights.
fn lights(desc: &SceneDesc, origin: DVec3) -> Vec<Light> {
    let mut lights: Vec<Light> = desc
        .lights
        .iter()
        .map(|l| match *l {
            LightDesc::Directional { direction, color } => {
                Light::Directional { direction: direction.as_dvec3().normalize().as_vec3(), color }
            }
            LightDesc::Point { position, color, attenuation } => {
                Light::Point { position: (position - origin).as_vec3(), color, attenuation }
            }
        })
        .collect();
    lights.extend(desc.area_lights.iter().map(|a| Light::Area {
        center: (a.center - origin).as_vec3(),
        radius: a.radius,
        color: a.color,
        attenuation: a.attenuation,
    }));
    lights
}

/// What the compiled scene needs, from the primitives it holds, its lights and materials.
/// [`CompiledScene::split_gain`] of these materials; `optics` as [`CompiledScene::optics`].
fn split_gain(features: &Features, materials: &[Material], optics: Option<&[Optics]>) -> f32 {
    let Some(optics) = optics.filter(|_| features.translucency) else {
        return 1.0;
    };
    materials
        .iter()
        .zip(optics)
        .map(|(m, o)| {
            let s = if features.reflection { m.specular.max_element() } else { 0.0 };
            (1.0 - o.translucency) * s + o.translucency
        })
        .fold(1.0, f32::max)
}

fn features(desc: &SceneDesc, leaves: &LeafArrays, instances: bool, lights: &[Light]) -> Features {
    let lit = desc.materials.iter().any(|m| m.diffuse != Vec3::ZERO || m.specular != Vec3::ZERO);
    Features {
        triangles: !leaves.triangles.is_empty() || instances,
        spheres: !leaves.spheres.is_empty(),
        shadows: !lights.is_empty() && lit,
        reflection: desc.max_depth > 1 && desc.materials.iter().any(|m| m.specular != Vec3::ZERO),
        vertex_normals: leaves.vertex_normals.is_some(),
        area_lights: !desc.area_lights.is_empty(),
        translucency: desc.optics.iter().any(|o| !o.is_opaque()),
        refraction: desc.optics.iter().any(|o| !o.is_opaque() && o.ior > 0.0),
        textures: leaves.texturing.is_some(),
    }
}

#[cfg(test)]
mod tests {
    use super::{Settings, expected_rays};
    use crate::scene::{Limits, parse_str};

    fn bound(text: &str, settings: Settings) -> u64 {
        let desc = parse_str(text, std::path::Path::new("rays.test"), &Limits::default()).expect("parses");
        expected_rays(&desc, &settings, 100)
    }

    #[test]
    fn the_ray_bound_counts_samples_lights_and_depth() {
        let lights = "size 10 10\ncamera 0 0 5 0 0 0 0 1 0 45\npoint 0 0 1 1 1 1\ndirectional 0 0 1 1 1 1\narea 0 0 2 .5 1 1 1\nareasamples 4\n";
        let diffuse = format!("{lights}diffuse .5 .5 .5\nsphere 0 0 0 1\n");
        // 100 pixels, a primary ray and 1 + 1 + 4 shadow rays each, depth 1 (nothing reflects).
        assert_eq!(bound(&diffuse, Settings::default()), 100 * 7);
        assert_eq!(
            bound(&diffuse, Settings { spp: 3, area_samples: Some(10), ..Settings::default() }),
            300 * 13
        );
        // A specular material: maxdepth (5 by default, here 3) levels.
        let shiny = format!("{lights}maxdepth 3\ndiffuse .5 .5 .5\nspecular .2 .2 .2\nsphere 0 0 0 1\n");
        assert_eq!(bound(&shiny, Settings::default()), 100 * 7 * 3);
        // Nothing lit (ambient and emission only): no shadow rays.
        let unlit =
            "size 10 10\ncamera 0 0 5 0 0 0 0 1 0 45\npoint 0 0 1 1 1 1\nambient .2 .2 .2\nsphere 0 0 0 1\n";
        assert_eq!(bound(unlit, Settings::default()), 100);
    }
}
