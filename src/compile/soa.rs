//! Structure-of-arrays primitive buffers, in BVH leaf order.
//!
//! Intersection data (what every traversal reads) is kept apart from shading data (read once per
//! hit), and each component has its own array so that a leaf's triangles load as contiguous lanes.

use glam::{Affine3A, Mat3, Vec3};

/// Which ray–triangle test the traversal runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Intersection {
    /// Woop, Benthin and Wald (JCGT 2013): no ray passes between triangles that share an edge.
    #[default]
    Watertight,
    /// Möller–Trumbore (JGT 1997): fewer operations, not watertight.
    MollerTrumbore,
}

/// Triangles as the kernels read them: the three world-space vertices, one array per component.
/// Every array has the same length; index `i` is triangle `i` in BVH leaf order. The vertices are
/// stored, not edges, so that a vertex shared by two triangles has the same bits in both (the
/// watertight kernel needs that); Möller–Trumbore computes its edges `v1 − v0`, `v2 − v0` from
/// them, the same bits the compiler would have stored. `mode` says which kernel the traversal runs.
#[derive(Clone, Debug, Default)]
pub struct TriangleSoa {
    pub v0: [Vec<f32>; 3],
    pub v1: [Vec<f32>; 3],
    pub v2: [Vec<f32>; 3],
    pub mode: Intersection,
}

impl TriangleSoa {
    pub fn len(&self) -> usize {
        self.v0[0].len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn push(&mut self, v: [Vec3; 3]) {
        for axis in 0..3 {
            self.v0[axis].push(v[0][axis]);
            self.v1[axis].push(v[1][axis]);
            self.v2[axis].push(v[2][axis]);
        }
    }

    /// Vertex 0 and the two edges `v1 − v0`, `v2 − v0` of triangle `i`.
    #[inline]
    pub fn get(&self, i: usize) -> [Vec3; 3] {
        let [v0, v1, v2] = self.vertices(i);
        [v0, v1 - v0, v2 - v0]
    }

    /// The three world-space vertices of triangle `i`.
    #[inline]
    pub fn vertices(&self, i: usize) -> [Vec3; 3] {
        let at = |a: &[Vec<f32>; 3]| Vec3::new(a[0][i], a[1][i], a[2][i]);
        [at(&self.v0), at(&self.v1), at(&self.v2)]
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
