//! Instancing: a `model` mesh placed several times is stored and built once, in object space,
//! and each `model` line that places it is an *instance*: one leaf of the scene's tree (the top
//! level) naming the mesh's own tree (the bottom level) and the instance's placement. This is the
//! two-level BVH of Wald, Benthin and Slusallek, "A Simple and Practical Method for Interactive
//! Ray Tracing of Dynamic Scenes" (2002), with one difference that keeps the images of the
//! flattened render:
//!
//! - The triangle test stays in render space. At a leaf of the mesh's tree, each triangle's
//!   render-space vertices are placed from the object-space ones by [`Placement::place`], the
//!   arithmetic the flattened compile applies to the same vertices, and the render-space ray is
//!   tested against them: same vertex bits, same kernel, so the same `t`, `u`, `v` as the
//!   flattened scene. Only the *culling* runs in object space: the ray is mapped there
//!   ([`Instance::object_ray`]) and tested against the mesh's boxes widened by a bound on every
//!   rounding between the two spaces, so no triangle that the render-space test would hit is
//!   culled. Closest hit with the `(t, prim)` tie rule is then independent of the tree, and
//!   equals the flattened scene's answer.
//! - Primitive ids stay one range: the triangles of instance `k` are
//!   `first..first + count`, in its mesh's leaf order, after the flattened triangles and before
//!   the spheres. Material, source line and texture are the instance's; vertex normals and
//!   texture coordinates are stored once per mesh (object space), and the shading normal is made
//!   at the hit with the instance's `normal_from_object`, as the flattened compile makes it.

use super::PrimId;
use super::bvh::{self, BvhQuality, Node, WideNode};
use super::soa::{BLOCK, TriangleSoa};
use crate::scene::{ModelDesc, SceneDesc};
use glam::{DAffine3, DMat3, DVec3, Mat3, Vec2, Vec3};
use obvhs::aabb::Aabb;

/// When `model` lines are compiled as instances of a shared mesh rather than flattened into
/// render-space triangles. Pixels are the same either way; the trade is memory and build time
/// (a mesh built once) against trace time (placing a leaf's vertices at every visit).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Instancing {
    /// Every `model` line is flattened (the one-level tree).
    #[default]
    Off,
    /// Meshes placed by two or more `model` lines are instanced.
    Auto,
    /// Every `model` line is an instance.
    On,
}

/// How a transform maps an object-space `f32` point into render space, exactly as the `f64`
/// product rounded once: the flattened compile and instance leaves both place vertices with it,
/// so they give the same bits.
#[derive(Clone, Copy, Debug)]
pub enum Placement {
    Identity,
    /// A translation by an `f32` vector: `p + t` in `f32` is correctly rounded, as `f64` would be.
    Translate(Vec3),
    General(DAffine3),
}

impl Placement {
    pub fn of(affine: &DAffine3) -> Placement {
        let affine = *affine;
        let t = affine.translation;
        if affine.matrix3 != DMat3::IDENTITY {
            Placement::General(affine)
        } else if t == DVec3::ZERO {
            Placement::Identity
        } else if t.as_vec3().as_dvec3() == t {
            Placement::Translate(t.as_vec3())
        } else {
            Placement::General(affine)
        }
    }

    /// Object-space point `p` in render space, rounded once from `f64`.
    #[inline(always)]
    pub fn place(&self, p: Vec3) -> Vec3 {
        match self {
            Placement::Identity => p,
            Placement::Translate(t) => p + *t,
            Placement::General(m) => m.transform_point3(p.as_dvec3()).as_vec3(),
        }
    }

    /// Eight object-space points, as rows `[x, y, z]` of eight lanes, placed as [`Placement::place`]
    /// places each: the same operations in the same order, so the same bits.
    #[inline(always)]
    pub fn place8(&self, p: &[[f32; BLOCK]; 3]) -> [[f32; BLOCK]; 3] {
        match self {
            Placement::Identity => *p,
            Placement::Translate(t) => {
                let t = t.to_array();
                std::array::from_fn(|a| std::array::from_fn(|l| p[a][l] + t[a]))
            }
            Placement::General(m) => {
                // `transform_point3`: ((x·c0 + y·c1) + z·c2) + t on each axis, rounded once.
                let [c0, c1, c2] =
                    [m.matrix3.x_axis, m.matrix3.y_axis, m.matrix3.z_axis].map(|c| c.to_array());
                let t = m.translation.to_array();
                let [x, y, z] = p.map(|row| row.map(f64::from));
                std::array::from_fn(|a| {
                    std::array::from_fn(|l| (x[l] * c0[a] + y[l] * c1[a] + z[l] * c2[a] + t[a]) as f32)
                })
            }
        }
    }
}

/// A mesh stored once: its triangles in object space and its own tree over them.
pub struct Mesh {
    /// Object-space vertices, in the leaf order of `nodes` (`mode` unused: the kernels test the
    /// placed vertices).
    pub triangles: TriangleSoa,
    /// The binary tree over `triangles` (object space): the scalar oracle's.
    pub nodes: Vec<Node>,
    /// Depth of `nodes`.
    pub depth: usize,
    /// The 4-wide tree collapsed from `nodes` ([`bvh::widen`]): single rays and packet lanes.
    pub wide: Vec<WideNode>,
    /// Depth of `wide`.
    pub wide_depth: usize,
    /// Object-space vertex normals of each triangle (leaf order), if the mesh has them.
    pub normals: Option<Vec<[Vec3; 3]>>,
    /// Texture coordinates of each triangle (leaf order), if the mesh has them.
    pub uv: Option<Vec<[Vec2; 3]>>,
    /// The largest magnitude of any object-space vertex coordinate.
    pub magnitude: f32,
    /// A sphere around every vertex, in object space: the centre of the root box and the largest
    /// distance of a vertex from it (`f64`, rounded up).
    pub sphere: (DVec3, f64),
}

/// One placement of a mesh.
#[derive(Clone, Debug)]
pub struct Instance {
    pub mesh: u32,
    /// Primitive id of the instance's first triangle; it has its mesh's triangle count.
    pub first: PrimId,
    pub placement: Placement,
    /// The inverse of the placement's `render_from_object`, in `f64`.
    pub object_from_render: DAffine3,
    /// `‖object_from_render‖∞` (largest row sum of its linear part).
    pub inverse_norm: f32,
    /// The ray-independent part of the culling pad: `magnitude + ‖B‖∞·(|T|∞ + W)` with `B` the
    /// linear part of `object_from_render`, `T` the translation of the placement and `W` the
    /// largest render-space coordinate of the instance's box.
    pub pad_base: f32,
    /// Inverse transpose of the model's transform (as the flattened compile rounds it).
    pub normal_from_object: Mat3,
    pub material: u32,
    pub line: u32,
    /// Index into the scene's textures, or [`super::NO_TEXTURE`].
    pub texture: u32,
    /// A render-space sphere around every placed vertex (centre, radius): the object-level cull
    /// test of `--object-culling` ([`Instance::sphere_missed`]).
    pub sphere: (DVec3, f64),
}

/// A render-space ray mapped into an instance's object space, for culling only.
#[derive(Clone, Copy, Debug)]
pub struct ObjectRay {
    pub o: [f32; 3],
    pub inv: [f32; 3],
    /// How far every box is widened on every side (object units).
    pub pad: f32,
}

/// The relative rounding bound the pad is made of: 64 units in the last place, where the sum of
/// the roundings it covers (vertex placement, the mapped origin and direction, the slack of the
/// triangle test) is below 8.
const PAD_ULPS: f32 = 64.0 * f32::EPSILON / 2.0;

impl Instance {
    /// The culling ray of render-space ray `(o, d)`: `o' = B·o + b`, `d' = B·d` in `f64` rounded
    /// to `f32` (the same parameter `t` on both), and the pad `δ` that covers every rounding
    /// between the two spaces. A point `x = o + t·d` of a placed triangle lies within
    /// `‖B‖·u·W` of the object triangle's image (each placed vertex is rounded once), and the
    /// `f32` mapped ray's point at `t` within `u·(|o'| + t|d'|) + ‖B‖·u·|o|` of `B·x + b`, where
    /// `t|d'| ≤ |o'| + magnitude + δ` inside the box; the triangle test may accept points a few
    /// ulps of `|o| + W` outside its triangle. `δ = 64u·(|o'|∞ + magnitude + ‖B‖∞(|o|∞ + |T|∞ + W))`
    /// exceeds their sum.
    #[inline(always)]
    pub fn object_ray(&self, o: [f32; 3], d: [f32; 3]) -> ObjectRay {
        let m = &self.object_from_render;
        let od = m.transform_point3(DVec3::from(o.map(f64::from))).as_vec3();
        let dd = m.transform_vector3(DVec3::from(d.map(f64::from))).as_vec3();
        let o_abs = o[0].abs().max(o[1].abs()).max(o[2].abs());
        let pad = PAD_ULPS * (od.abs().max_element() + self.pad_base + self.inverse_norm * o_abs);
        ObjectRay { o: od.to_array(), inv: dd.to_array().map(crate::simd::safe_recip1), pad }
    }

    /// Whether the ray `o + t·d`, `t` in `[t_min, t_max]`, surely misses the instance's bounding
    /// sphere (then the tree's box tests would cull every placed triangle). Computed in `f64`,
    /// with the sphere widened by a relative 10⁻⁶ so that the rounding of this test never culls a
    /// hit, and by what the box tests let pass: a box test keeps a ray that misses the box by up
    /// to `BOX_FAR_SCALE − 1` of the distance along it (and so does the Möller–Trumbore
    /// candidates' test of a triangle's box, `trace::triangle`), which at `t = 10⁹` is 3·10⁴.
    /// The sphere, which holds the placed vertices, is taken √3 times larger (so that it holds
    /// the box of every placed triangle) and widened by twice that slack at the ray's nearest
    /// approach to its centre, and the interval's ends are scaled as the box tests scale theirs.
    /// Without the widening, `--object-culling` on instances culled Möller–Trumbore hits that the
    /// flattened scene takes (a fuzzed scene: a sky mesh seen from 4·10⁹ away).
    #[inline]
    pub fn sphere_missed(&self, o: [f32; 3], d: [f32; 3], t_min: f32, t_max: f32) -> bool {
        let slack = f64::from(crate::util::float::BOX_FAR_SCALE) - 1.0;
        let (o, d) = (DVec3::from(o.map(f64::from)), DVec3::from(d.map(f64::from)));
        let dd = d.length_squared();
        let (c, r) = self.sphere;
        let oc = c - o;
        let tc = oc.dot(d) / dd;
        let r = (r * 3f64.sqrt()) * (1.0 + 1e-6 + 2.0 * slack) + 2.0 * slack * tc.abs() * dd.sqrt();
        let miss2 = (oc - tc * d).length_squared() - r * r;
        if miss2 > 0.0 {
            return true;
        }
        // The chord's half length in t, widened as the radius is.
        let h = (-miss2 / dd).sqrt() * (1.0 + 1e-6) + 1e-6 * tc.abs();
        let scale = 1.0 + slack;
        (tc + h) * scale < f64::from(t_min) || tc - h > f64::from(t_max) * scale
    }
}

/// Every instance of a scene and the meshes they place; empty when nothing is instanced.
#[derive(Default)]
pub struct Instances {
    pub meshes: Vec<Mesh>,
    /// By increasing [`Instance::first`].
    pub list: Vec<Instance>,
    /// The primitive ids of every instanced triangle: `range.start` is the number of flattened
    /// triangles.
    pub range: std::ops::Range<u32>,
    /// Whether a ray's test of an instance starts with its bounding sphere
    /// ([`Instance::sphere_missed`]): `--object-culling` on an instanced scene.
    pub culling: bool,
}

impl Instances {
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Instanced triangles (over all instances).
    pub fn triangle_count(&self) -> usize {
        self.range.len()
    }

    /// Whether primitive `prim` is an instanced triangle.
    #[inline]
    pub fn contains(&self, prim: usize) -> bool {
        self.range.contains(&(prim as u32))
    }

    /// The instance and the mesh triangle (leaf order) of instanced triangle `prim`.
    #[inline]
    pub fn locate(&self, prim: usize) -> (&Instance, usize) {
        let k = self.list.partition_point(|i| i.first as usize <= prim) - 1;
        let inst = &self.list[k];
        (inst, prim - inst.first as usize)
    }

    /// The render-space vertices of mesh triangle `j` as placed by `inst`.
    #[inline(always)]
    pub fn vertices(&self, inst: &Instance, j: usize) -> [Vec3; 3] {
        self.meshes[inst.mesh as usize].triangles.vertices(j).map(|p| inst.placement.place(p))
    }

    /// Bytes of what the traversal reads: every mesh's tree and vertices, and the instances.
    pub fn bytes(&self) -> usize {
        self.meshes
            .iter()
            .map(|m| {
                m.nodes.len() * size_of::<Node>() + m.wide.len() * size_of::<WideNode>() + m.triangles.bytes()
            })
            .sum::<usize>()
            + self.list.len() * size_of::<Instance>()
    }
}

/// Which `model` lines of `desc` to instance: those that `instancing` asks for (none for the
/// reference engine, which reads `f64` vertices of every triangle), whose mesh has triangles and
/// whose placement is invertible, well conditioned (`‖A‖·‖A⁻¹‖ < 10⁶`) and finite, so that the
/// culling pad stays small and finite. The others are flattened.
pub(super) fn choose(
    desc: &SceneDesc,
    instancing: Instancing,
    reference: bool,
    render_from_object: &[DAffine3],
) -> Vec<bool> {
    let mut uses = vec![0usize; desc.meshes.len()];
    for m in &desc.models {
        uses[m.mesh as usize] += 1;
    }
    desc.models
        .iter()
        .map(|m| {
            let wanted = match instancing {
                Instancing::Off => false,
                Instancing::Auto => uses[m.mesh as usize] >= 2,
                Instancing::On => true,
            };
            wanted
                && !reference
                && !desc.meshes[m.mesh as usize].triangles.is_empty()
                && well_conditioned(&render_from_object[m.transform as usize])
        })
        .collect()
}

/// `‖M‖∞`, the largest row sum of `|M|`.
fn norm_inf(m: &DMat3) -> f64 {
    (0..3).map(|r| m.row(r).abs().element_sum()).fold(0.0, f64::max)
}

fn well_conditioned(a: &DAffine3) -> bool {
    let det = a.matrix3.determinant();
    if !(det.is_finite() && det != 0.0 && a.is_finite()) {
        return false;
    }
    let inv = a.inverse();
    let cond = norm_inf(&a.matrix3) * norm_inf(&inv.matrix3);
    inv.is_finite() && cond < 1e6
}

/// Builds each mesh that `instanced` models place (once) and the instances, numbered from
/// primitive id `first`; returns them with each instance's render-space box (for the top tree),
/// in the order of the instanced models. A model whose box or pad is not finite in `f32` is
/// left out of `instanced` (flattened instead): call before the flattened triangles are
/// gathered.
pub(super) fn build(
    desc: &SceneDesc,
    instanced: &mut [bool],
    render_from_object: &[DAffine3],
    quality: BvhQuality,
    threads: usize,
) -> (Vec<Mesh>, Vec<(Instance, Aabb)>) {
    let mut mesh_of = vec![u32::MAX; desc.meshes.len()];
    let mut meshes = Vec::new();
    let mut out = Vec::new();
    for (k, model) in desc.models.iter().enumerate() {
        if !instanced[k] {
            continue;
        }
        let m = model.mesh as usize;
        if mesh_of[m] == u32::MAX {
            mesh_of[m] = meshes.len() as u32;
            meshes.push(build_mesh(&desc.meshes[m], quality, threads));
        }
        let mesh = &meshes[mesh_of[m] as usize];
        let a = render_from_object[model.transform as usize];
        match instance(desc, model, mesh_of[m], mesh, &a) {
            Some(i) => out.push(i),
            None => instanced[k] = false,
        }
    }
    (meshes, out)
}

/// The mesh's tree and arrays in object space.
fn build_mesh(mesh: &crate::model::Mesh, quality: BvhQuality, threads: usize) -> Mesh {
    let corners = |j: usize| mesh.triangles[j].map(|v| mesh.positions[v as usize]);
    let n = mesh.triangles.len();
    let bound = |j: usize| Aabb::from_points(&corners(j).map(Into::into));
    let flat = bvh::build(n, &bound, n, &[], quality, threads);
    let mut triangles = TriangleSoa::default();
    for &j in &flat.triangle_order {
        triangles.push(corners(j as usize));
    }
    fn per_corner<T: Copy>(mesh: &crate::model::Mesh, order: &[u32], a: &[T]) -> Vec<[T; 3]> {
        order.iter().map(|&j| mesh.triangles[j as usize].map(|v| a[v as usize])).collect()
    }
    let normals = mesh.normals.as_deref().map(|vn| per_corner(mesh, &flat.triangle_order, vn));
    let uv = mesh.uvs.as_deref().map(|uv| per_corner(mesh, &flat.triangle_order, uv));
    let magnitude = mesh.positions.iter().fold(0.0f32, |m, p| m.max(p.abs().max_element()));
    let depth = flat.depth;
    let (wide, wide_depth) = bvh::widen(&flat.nodes);
    let root = &flat.nodes[0];
    let centre = (DVec3::from(root.min.map(f64::from)) + DVec3::from(root.max.map(f64::from))) * 0.5;
    let radius = mesh.positions.iter().map(|p| p.as_dvec3().distance(centre)).fold(0.0f64, f64::max);
    let sphere = (centre, radius * (1.0 + 1e-12));
    Mesh { triangles, nodes: flat.nodes, depth, wide, wide_depth, normals, uv, magnitude, sphere }
}

/// The instance of `mesh` that `model` places by `a` (`render_from_object`), and its
/// render-space box, if both are finite.
fn instance(
    desc: &SceneDesc,
    model: &ModelDesc,
    index: u32,
    mesh: &Mesh,
    a: &DAffine3,
) -> Option<(Instance, Aabb)> {
    let root = &mesh.nodes[0];
    // The box of the exact images of the root box's corners, widened by the rounding of each
    // placed vertex (`u·|x|`, here twice that) so that every placed vertex lies inside.
    let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
    for c in 0..8 {
        let pick =
            |bit: usize, axis: usize| f64::from(if c & bit == 0 { root.min[axis] } else { root.max[axis] });
        let p = a.transform_point3(DVec3::new(pick(1, 0), pick(2, 1), pick(4, 2)));
        (lo, hi) = (lo.min(p), hi.max(p));
    }
    let w = lo.abs().max(hi.abs()).max_element();
    let slack = w * f64::from(f32::EPSILON);
    let lo = (lo - DVec3::splat(slack)).as_vec3().to_array().map(f32::next_down);
    let hi = (hi + DVec3::splat(slack)).as_vec3().to_array().map(f32::next_up);
    let b = a.inverse();
    let inverse_norm = norm_inf(&b.matrix3) as f32;
    let pad_base = mesh.magnitude + inverse_norm * (a.translation.abs().max_element() + w) as f32;
    let finite = pad_base.is_finite() && lo.iter().chain(&hi).all(|x| x.is_finite());
    if !finite {
        return None;
    }
    let normal_from_object =
        DMat3::from_mat4(desc.transforms[model.transform as usize]).inverse().transpose().as_mat3();
    // The mesh's sphere placed: its centre mapped, its radius scaled by the Frobenius norm of
    // the linear part (at least the largest stretch), plus the rounding of each placed vertex to
    // `f32` (at most `u·|x|` per coordinate, here twice that on the largest one, w).
    let (centre, radius) = mesh.sphere;
    let m = &a.matrix3;
    let stretch = (m.x_axis.length_squared() + m.y_axis.length_squared() + m.z_axis.length_squared()).sqrt();
    let sphere = (a.transform_point3(centre), radius * stretch + 2.0 * 3f64.sqrt() * slack);
    let inst = Instance {
        mesh: index,
        first: 0,
        placement: Placement::of(a),
        object_from_render: b,
        inverse_norm,
        pad_base,
        normal_from_object,
        material: model.material,
        line: model.line,
        texture: model.texture,
        sphere,
    };
    let finite = sphere.0.is_finite() && sphere.1.is_finite();
    finite.then(|| (inst, Aabb::new(Vec3::from(lo).into(), Vec3::from(hi).into())))
}
