//! Structure-of-arrays primitive buffers, in BVH leaf order.
//!
//! Intersection data (what every traversal reads) is kept apart from shading data (read once per
//! hit), and each component has its own array so that a leaf's triangles load as contiguous lanes.

use glam::{Affine3A, Mat3, Vec3};

/// Triangles as Möller–Trumbore wants them: one vertex and two edges, world space, one array per
/// component. Every array has the same length; index `i` is triangle `i` in BVH leaf order.
#[derive(Clone, Debug, Default)]
pub struct TriangleSoa {
    pub v0: [Vec<f32>; 3],
    /// `v1 - v0`.
    pub e1: [Vec<f32>; 3],
    /// `v2 - v0`.
    pub e2: [Vec<f32>; 3],
}

impl TriangleSoa {
    pub fn len(&self) -> usize {
        self.v0[0].len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn push(&mut self, v: [Vec3; 3]) {
        let e1 = v[1] - v[0];
        let e2 = v[2] - v[0];
        for axis in 0..3 {
            self.v0[axis].push(v[0][axis]);
            self.e1[axis].push(e1[axis]);
            self.e2[axis].push(e2[axis]);
        }
    }

    /// Vertex 0 and the two edges of triangle `i`.
    #[inline]
    pub fn get(&self, i: usize) -> [Vec3; 3] {
        let at = |a: &[Vec<f32>; 3]| Vec3::new(a[0][i], a[1][i], a[2][i]);
        [at(&self.v0), at(&self.e1), at(&self.e2)]
    }

    /// The three world-space vertices of triangle `i`.
    pub fn vertices(&self, i: usize) -> [Vec3; 3] {
        let [v0, e1, e2] = self.get(i);
        [v0, v0 + e1, v0 + e2]
    }

    pub fn bytes(&self) -> usize {
        9 * self.len() * size_of::<f32>()
    }
}

/// Spheres and ellipsoids as affine maps from world space to the space where the primitive is the
/// unit sphere at the origin. Row-major 3×4 matrices, one array per entry: `unit_from_world[r][c]`.
#[derive(Clone, Debug, Default)]
pub struct SphereSoa {
    pub unit_from_world: [[Vec<f32>; 4]; 3],
}

impl SphereSoa {
    pub fn len(&self) -> usize {
        self.unit_from_world[0][0].len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn push(&mut self, unit_from_world: Affine3A) {
        let m = unit_from_world.matrix3;
        let t = unit_from_world.translation;
        for r in 0..3 {
            let row = m.row(r);
            for c in 0..3 {
                self.unit_from_world[r][c].push(row[c]);
            }
            self.unit_from_world[r][3].push(t[r]);
        }
    }

    /// The affine map of sphere `i`.
    pub fn get(&self, i: usize) -> Affine3A {
        let e = |r: usize, c: usize| self.unit_from_world[r][c][i];
        let m = Mat3::from_cols(
            Vec3::new(e(0, 0), e(1, 0), e(2, 0)),
            Vec3::new(e(0, 1), e(1, 1), e(2, 1)),
            Vec3::new(e(0, 2), e(1, 2), e(2, 2)),
        );
        Affine3A::from_mat3_translation(m, Vec3::new(e(0, 3), e(1, 3), e(2, 3)))
    }

    pub fn bytes(&self) -> usize {
        12 * self.len() * size_of::<f32>()
    }
}
