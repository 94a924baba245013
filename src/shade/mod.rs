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

pub mod camera;
pub mod light;

use crate::compile::{CompiledScene, NO_HIT};
use crate::trace::scalar::gamma;
use crate::trace::sphere::Sph;
use crate::trace::stream::{Packings, Tracer};
use crate::trace::{Hit, Ray};
use camera::Tile;
use glam::Vec3;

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
            let [v0, e1, e2] = scene.triangles.get(prim);
            let (u, v) = (hit.u, hit.v);
            let p = v0 + u * e1 + v * e2;
            let p_err = gamma(7) * (v0.abs() + (u * e1).abs() + (v * e2).abs());
            let ng = e1.cross(e2).normalize_or_zero();
            let n = match &scene.vertex_normals {
                Some(normals) => {
                    let [n0, n1, n2] = normals[prim];
                    ((1.0 - u - v) * n0 + u * n1 + v * n2).normalize_or(ng)
                }
                None => ng,
            };
            (p, p_err, ng, n)
        } else {
            let j = prim - scene.triangle_count();
            let s = Sph::load(&scene.spheres, j);
            let row = |r: usize| Vec3::new(s.m[r][0], s.m[r][1], s.m[r][2]);
            let (r0, r1, r2) = (row(0), row(1), row(2));
            let t3 = Vec3::new(s.m[0][3], s.m[1][3], s.m[2][3]);
            let unit = |q: Vec3| Vec3::new(r0.dot(q), r1.dot(q), r2.dot(q));
            let pu = (unit(ray.origin) + t3 + hit.t * unit(ray.dir)).normalize();
            let m = scene.sphere_world_from_unit[j];
            let p = m.transform_point3(pu);
            let lin = glam::Mat3::from(m.matrix3);
            let abs_lin = glam::Mat3::from_cols(lin.x_axis.abs(), lin.y_axis.abs(), lin.z_axis.abs());
            let p_err = gamma(8) * (abs_lin * pu.abs() + Vec3::from(m.translation).abs());
            let n = (pu.x * r0 + pu.y * r1 + pu.z * r2).normalize();
            (p, p_err, n, n)
        };
        let flip = if ng.dot(ray.dir) > 0.0 { -1.0 } else { 1.0 };
        Surface { p, p_err, ng: ng * flip, n: n * flip, material: scene.material[prim] }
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

/// Rays of each kind traced for a tile (or a whole image).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCounts {
    pub primary: u64,
    pub shadow: u64,
    pub reflection: u64,
}

impl RayCounts {
    pub fn total(&self) -> u64 {
        self.primary + self.shadow + self.reflection
    }

    pub fn add(&mut self, o: &RayCounts) {
        self.primary += o.primary;
        self.shadow += o.shadow;
        self.reflection += o.reflection;
    }
}

/// Per-worker buffers, reused from tile to tile.
#[derive(Default)]
pub struct TileScratch {
    /// Surface, incoming direction, pixel and throughput of each hit of the current depth.
    surfaces: Vec<(Surface, Vec3, u32, Vec3)>,
    rays: Vec<Ray>,
    /// Tile-local pixel and throughput of each ray in `rays`.
    paths: Vec<(u32, Vec3)>,
    hits: Vec<Hit>,
    shadow_rays: Vec<Ray>,
    /// Tile-local pixel and unshadowed contribution of each shadow ray.
    shadow_paths: Vec<(u32, Vec3)>,
    blocked: Vec<bool>,
    next_rays: Vec<Ray>,
    next_paths: Vec<(u32, Vec3)>,
    pixels: Vec<u32>,
}

/// Renders one tile into `out` (linear RGB, row-major within the tile, unclamped).
pub fn shade_tile(
    tracer: &mut Tracer,
    packings: &Packings,
    tile: &Tile,
    s: &mut TileScratch,
    out: &mut Vec<Vec3>,
) -> RayCounts {
    let scene = tracer.scene;
    let features = scene.features;
    out.clear();
    out.resize(tile.pixel_count(), Vec3::ZERO);
    let mut counts = RayCounts::default();

    s.rays.clear();
    s.pixels.clear();
    camera::primary_rays(&scene.camera, tile, &mut s.rays, &mut s.pixels);
    s.paths.clear();
    s.paths.extend(s.pixels.iter().map(|&p| (p, Vec3::ONE)));
    counts.primary = s.rays.len() as u64;

    for depth in 0..scene.max_depth {
        if s.rays.is_empty() {
            break;
        }
        let packing = if depth == 0 { packings.primary } else { packings.reflection };
        tracer.intersect(&s.rays, packing, &mut s.hits);
        let spawn_mirror = features.reflection && depth + 1 < scene.max_depth;
        s.shadow_rays.clear();
        s.shadow_paths.clear();
        s.next_rays.clear();
        s.next_paths.clear();
        s.surfaces.clear();
        for ((ray, &(pixel, throughput)), hit) in s.rays.iter().zip(&s.paths).zip(&s.hits) {
            if !hit.is_hit() {
                continue;
            }
            let surface = Surface::at(scene, ray, hit);
            let m = &scene.materials[surface.material as usize];
            out[pixel as usize] += throughput * (m.ambient + m.emission);
            let d = ray.dir.normalize();
            if spawn_mirror && m.specular != Vec3::ZERO {
                let r = d - 2.0 * d.dot(surface.n) * surface.n;
                let origin = surface.offset_origin(r);
                s.next_rays.push(Ray { origin, dir: r, t_min: 0.0, t_max: f32::INFINITY });
                s.next_paths.push((pixel, throughput * m.specular));
            }
            if features.shadows {
                s.surfaces.push((surface, d, pixel, throughput));
            }
        }
        // Shadow rays light by light, so that each light's rays form a coherent run; per pixel
        // the contributions still arrive in light order.
        for light in &scene.lights {
            for &(surface, d, pixel, throughput) in &s.surfaces {
                let m = &scene.materials[surface.material as usize];
                let ls = light::sample(light, surface.p);
                let n_dot_l = surface.n.dot(ls.l).max(0.0);
                let h = (ls.l - d).normalize_or_zero();
                let n_dot_h = surface.n.dot(h).max(0.0);
                let spec = if m.specular == Vec3::ZERO { 0.0 } else { n_dot_h.powf(m.shininess) };
                let c = throughput * ls.radiance * (m.diffuse * n_dot_l + m.specular * spec);
                if c == Vec3::ZERO {
                    continue;
                }
                s.shadow_rays.push(ls.shadow_ray(surface.offset_origin(ls.l)));
                s.shadow_paths.push((pixel, c));
            }
        }
        if !s.shadow_rays.is_empty() {
            tracer.occluded(&s.shadow_rays, packings.shadow, &mut s.blocked);
            counts.shadow += s.shadow_rays.len() as u64;
            for (&(pixel, c), &blocked) in s.shadow_paths.iter().zip(&s.blocked) {
                if !blocked {
                    out[pixel as usize] += c;
                }
            }
        }
        std::mem::swap(&mut s.rays, &mut s.next_rays);
        std::mem::swap(&mut s.paths, &mut s.next_paths);
        counts.reflection += s.rays.len() as u64;
    }
    counts
}
