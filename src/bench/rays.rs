//! The rays a benchmark traces: each kind a render traces, generated once per scene with the
//! scalar oracle and kept per tile, as the renderer's streams are; and a generated mesh scene.

use crate::compile::CompiledScene;
use crate::compile::camera::primary_rays;
use crate::shade::{Surface, light};
use crate::trace::{Ray, scalar};
use crate::util::rect::tiles;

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
    pub(crate) fn any_hit(self) -> bool {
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
        // In the order the shader queues them: in runs of hits toward every light in turn, or
        // light by light over the tile.
        let run = crate::shade::shadow_run_of(scene, surfaces.len());
        for hits in surfaces.chunks(run) {
            for l in &scene.lights {
                for surface in hits {
                    let ls = light::sample(l, surface.p);
                    s.push(ls.shadow_ray(surface.offset_origin(ls.l)));
                }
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
