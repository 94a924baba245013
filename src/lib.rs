//! rt: a packet ray tracer for the `.test` scene format.
//!
//! The modules follow the pipeline, each using only those before it:
//! [`scene`] (text → description) → [`compile`] (flat arrays and BVH) → [`simd`] and [`trace`]
//! (rays → hits) → [`shade`] (hits → colours) → [`image_io`] (colours → file), with [`render`]
//! tying them together and [`bench`] measuring the tracers. [`model`] (OBJ meshes) and [`texture`]
//! (images) are the files the scene's `model` command loads. [`util`] sits below every stage: float
//! error bounds, the ray segment, pixel rectangles and safe file reading.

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
