//! # morphface
//!
//! 3D morphable models of human faces with expressions, after Chu, Romdhani
//! and Chen, "3D morphable model for human faces with expressions": dense
//! registration of raw face scans onto a template, identity and expression
//! PCA models, and the applications built on them, behind a stable C ABI.
//!
//! The modules mirror the pipeline:
//! - [`face`]: the iBUG-68 landmark scheme and the inter-ocular distance;
//! - [`mesh`]: the triangle mesh type, topology, geometry, Laplacians,
//!   deformation gradients and repairs;
//! - [`io`]: mesh and landmark file formats;
//! - [`spatial`]: exact closest points, nearest neighbours, correspondence rules;
//! - [`rigid`]: similarity alignment from landmarks (robust to wrong ones) and ICP;
//! - [`register`]: the template and the non-rigid registration (the paper's
//!   Laplacian method and Amberg's NICP);
//! - [`model`]: the ICT model, the registration prior, and the two-PCA
//!   morphable model (building, storage, fitting with its posterior, evaluation);
//! - [`apps`]: occlusion reconstruction, compression, caricatures;
//! - [`synth`]: the range-scanner simulator and synthetic training sets;
//! - [`render`]: a small software renderer for looking at results;
//! - [`ffi`]: the `extern "C"` interface (header `include/morphface.h`).
//!
//! Units are those of the input data throughout; nothing is rescaled
//! silently. Coordinates are right-handed; triangles are counter-clockwise
//! seen from the side their normal points to.

// Index loops read like the formulas they implement (corner k, axis a).
#![allow(clippy::needless_range_loop)]

pub mod apps;
mod checks;
pub mod face;
pub mod ffi;
pub mod io;
pub mod linalg;
pub mod mesh;
pub mod model;
pub mod parallel;
pub mod register;
pub mod render;
pub mod rigid;
mod schedule;
pub mod spatial;
pub mod synth;

pub use mesh::{MeshError, TriMesh};
