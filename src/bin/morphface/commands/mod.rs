//! One file per command: its arguments (a clap `Args` struct), its `run`, and what only it uses.

pub(crate) mod align;
pub(crate) mod animate;
pub(crate) mod batch;
pub(crate) mod build_model;
pub(crate) mod caricature;
pub(crate) mod closest;
pub(crate) mod compare;
pub(crate) mod convert;
pub(crate) mod denoise;
pub(crate) mod evaluate;
pub(crate) mod export_model;
pub(crate) mod fit;
pub(crate) mod import_model;
pub(crate) mod inspect;
pub(crate) mod landmarks;
pub(crate) mod laplacian;
pub(crate) mod make_prior;
pub(crate) mod reconstruct;
pub(crate) mod register;
pub(crate) mod render;
pub(crate) mod repair;
pub(crate) mod sample;
pub(crate) mod synth;
pub(crate) mod synth_faces;
