//! Linear face models. For now: the ICT face model, the default template's
//! source and the generator of faces with known correspondence.

pub mod ict;
pub mod prior;
