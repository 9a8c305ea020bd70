//! Linear face models: the ICT face model (the default template's source
//! and the generator of faces with known correspondence), the shape prior
//! that registration starts from, and the two-PCA morphable model of the
//! paper's section 4 with its building, fitting and evaluation.

pub mod build;
pub mod evaluate;
pub mod fit;
#[cfg(feature = "hdf5")]
pub mod hdf5;
pub mod ict;
pub mod morphable;
pub mod prior;

pub use build::{
    Alignment, BuildOptions, BuildReport, ExpressionOrigin, PcaMethod, TrainingFace, Truncation, build_model,
};
pub use fit::{FitOptions, ModelFit, fit_mesh};
pub use morphable::{Coefficients, ModelError, MorphableModel, Subspace};
