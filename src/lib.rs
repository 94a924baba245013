//! rt: a packet ray tracer for the `.test` scene format.
//!
//! The modules follow the pipeline, each using only those before it (no module imports a later
//! stage, and none imports the command line: clap lives in the binary's `cli.rs`):
//!
//! - [`util`]: the vocabulary below every stage, using none: float error bounds, the ray segment,
//!   pixel rectangles, safe file reading and writing, digests, the memory budget, the pinned
//!   worker pool, what the build is, resident memory.
//! - [`scene`]: text → [`scene::SceneDesc`] (parser, parallel scanner, encodings, errors with
//!   file:line); [`model`] (OBJ meshes) and [`texture`] (images) are the files its `model`
//!   command loads.
//! - [`compile`]: description → [`compile::CompiledScene`]: the pixel settings, the camera, the
//!   structure-of-arrays buffers, the binary BVH and the 4-wide tree collapsed from it, and their
//!   `validate`.
//! - [`simd`] and [`trace`]: rays → hits (the scalar oracle, packets, groups, single rays through
//!   the wide tree, the stream tracer).
//! - [`shade`]: hits → colours (the shading formula over streams, light sampling, optics).
//! - [`image_io`]: colours → files (PNG, PPM, EXR, PFM; partial images and their metadata).
//! - [`render`]: the whole render (parse → compile → tiles → shade → image) and its summary.
//! - Tools over renders: [`merge`] (partial images back into one), [`compare`] (`rt diff`'s
//!   measures and gates), [`bench`](mod@bench) (the measurement harness: rays, engines, agreement, report,
//!   the Embree adapter) and `embree` (the safe wrapper over Embree 3, behind the `embree`
//!   feature).

pub mod bench;
pub mod compare;
pub mod compile;
#[cfg(feature = "embree")]
pub mod embree;
pub mod image_io;
pub mod merge;
pub mod model;
pub mod render;
pub mod scene;
pub mod shade;
pub mod simd;
pub mod texture;
pub mod trace;
pub mod util;
