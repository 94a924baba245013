//! rt as a library: trace your own rays against a compiled scene, closest hits (`intersect`) and
//! any hits (`occluded`), through the packet engine and the scalar oracle.
//!
//! `cargo run --release --example trace_rays`

use glam::Vec3;
use rt::compile::{CompileOptions, compile};
use rt::scene::{Limits, parse_str};
use rt::trace::Ray;
use rt::trace::stream::{Engine, Packing, Tracer};
use std::path::Path;

/// A unit sphere at the origin and a triangle behind it (the camera and size are required by the
/// format but unused here).
const SCENE: &str = "\
size 1 1
camera 0 0 5 0 0 0 0 1 0 45
sphere 0 0 0 1
vertex -4 -4 -3
vertex 4 -4 -3
vertex 0 4 -3
tri 0 1 2
";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let desc = parse_str(SCENE, Path::new("rays.test"), &Limits::default())?;
    let scene = compile(&desc, &CompileOptions::default());

    // A fan of rays from z = 5 toward -z: the middle ones hit the sphere, the outer ones the
    // triangle or nothing. t_min/t_max bound the segment, in units of `dir`'s length.
    let rays: Vec<Ray> = (0..16)
        .map(|i| {
            let x = -3.0 + 6.0 * i as f32 / 15.0;
            Ray {
                origin: Vec3::new(x, 0.0, 5.0),
                dir: Vec3::new(0.0, 0.0, -1.0),
                t_min: 0.0,
                t_max: f32::INFINITY,
            }
        })
        .collect();

    let mut packet = Tracer::new(&scene, Engine::Packet);
    let mut hits = Vec::new();
    packet.intersect(&rays, Packing::Group, &mut hits);

    // The scalar single-ray path is the oracle: the same hits, bit for bit.
    let mut scalar = Tracer::new(&scene, Engine::Scalar);
    let mut oracle = Vec::new();
    scalar.intersect(&rays, Packing::Group, &mut oracle);
    assert_eq!(hits, oracle);

    let triangles = scene.triangle_count();
    for (ray, hit) in rays.iter().zip(&hits) {
        if hit.is_hit() {
            // Primitives are numbered triangles first, then spheres.
            let kind = if (hit.prim as usize) < triangles { "triangle" } else { "sphere" };
            println!("x = {:+.2}: {kind} {} at t = {:.4}", ray.origin.x, hit.prim, hit.t);
        } else {
            println!("x = {:+.2}: miss", ray.origin.x);
        }
    }

    // Shadow-style queries: is anything within 4.5 units of the origin along the ray?
    let short: Vec<Ray> = rays.iter().map(|r| Ray { t_max: 4.5, ..*r }).collect();
    let mut blocked = Vec::new();
    packet.occluded(&short, Packing::Group, &mut blocked);
    println!("{} of {} short segments blocked", blocked.iter().filter(|&&b| b).count(), short.len());
    Ok(())
}
