//! Any bytes as an OBJ file: `Mesh::parse_within` must return a mesh or an error, never panic, and
//! stay within its budget (64 MiB, 65536 triangles); an accepted mesh holds only indices in range
//! and finite vertices.
#![no_main]

use libfuzzer_sys::fuzz_target;
use rt::model::Mesh;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(mesh) = Mesh::parse_within(data, Path::new("fuzz.obj"), 1 << 16, 64 << 20) else { return };
    assert!(!mesh.triangles.is_empty() && mesh.triangles.len() <= 1 << 16);
    let n = mesh.positions.len();
    assert!(mesh.triangles.iter().flatten().all(|&i| (i as usize) < n));
    assert!(mesh.positions.iter().all(|p| p.is_finite()));
    let (lo, hi) = mesh.bounds();
    assert!(lo.is_finite() && hi.is_finite() && lo.cmple(hi).all());
});
