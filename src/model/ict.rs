//! The ICT Face Model (USC ICT, MIT licence) as shipped in
//! `ict_face_only.npz`: a neutral face, 100 identity modes (offsets, weights
//! ~ N(0, 1)) and 53 ARKit-style expression blendshapes (offsets, weights in
//! [0, 1]), all on one topology, in centimetres.

use crate::io::IoError;
use crate::io::npz::{read_array, read_ict_template, read_strings};
use crate::mesh::TriMesh;
use nalgebra::Point3;
use std::path::Path;

/// The ICT model in memory (about 20 MB as f32).
pub struct IctModel {
    /// The neutral face with its triangles.
    pub neutral: TriMesh,
    /// iBUG-68 landmark vertices.
    pub landmarks: Vec<u32>,
    /// `identity[k][3 v + c]`: mode k, vertex v, coordinate c.
    pub identity: Vec<Vec<f32>>,
    pub expressions: Vec<Vec<f32>>,
    pub expression_names: Vec<String>,
}

/// The seven prototypic expressions, as mixes of the ARKit shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Expression {
    Neutral,
    Happy,
    Sad,
    Surprise,
    Anger,
    Disgust,
    Fear,
}

impl Expression {
    pub const ALL: [Expression; 7] = [
        Expression::Neutral,
        Expression::Happy,
        Expression::Sad,
        Expression::Surprise,
        Expression::Anger,
        Expression::Disgust,
        Expression::Fear,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Expression::Neutral => "neutral",
            Expression::Happy => "happy",
            Expression::Sad => "sad",
            Expression::Surprise => "surprise",
            Expression::Anger => "anger",
            Expression::Disgust => "disgust",
            Expression::Fear => "fear",
        }
    }

    /// The blendshape weights (by ARKit name, `_LR` meaning both sides).
    pub fn blendshapes(self) -> &'static [(&'static str, f64)] {
        match self {
            Expression::Neutral => &[],
            Expression::Happy => &[
                ("mouthSmile_LR", 0.9),
                ("cheekSquint_LR", 0.5),
                ("eyeSquint_LR", 0.3),
                ("jawOpen", 0.15),
            ],
            Expression::Sad => &[
                ("mouthFrown_LR", 0.8),
                ("browInnerUp_LR", 0.7),
                ("mouthShrugLower", 0.4),
                ("mouthPress_LR", 0.2),
            ],
            Expression::Surprise => &[
                ("browInnerUp_LR", 0.9),
                ("browOuterUp_LR", 0.9),
                ("eyeWide_LR", 0.7),
                ("jawOpen", 0.6),
                ("mouthFunnel", 0.2),
            ],
            Expression::Anger => &[
                ("browDown_LR", 0.9),
                ("noseSneer_LR", 0.5),
                ("mouthPress_LR", 0.5),
                ("eyeSquint_LR", 0.4),
                ("jawForward", 0.2),
            ],
            Expression::Disgust => &[
                ("noseSneer_LR", 0.9),
                ("mouthUpperUp_LR", 0.7),
                ("browDown_LR", 0.4),
                ("cheekSquint_LR", 0.4),
            ],
            Expression::Fear => &[
                ("browInnerUp_LR", 0.8),
                ("eyeWide_LR", 0.8),
                ("mouthStretch_LR", 0.7),
                ("jawOpen", 0.35),
                ("browOuterUp_LR", 0.3),
            ],
        }
    }
}

impl IctModel {
    pub fn load(path: impl AsRef<Path>) -> Result<IctModel, IoError> {
        let path = path.as_ref();
        let (neutral, landmarks) = read_ict_template(path)?;
        let n3 = neutral.vertex_count() * 3;
        let modes = |name: &str| -> Result<Vec<Vec<f32>>, IoError> {
            let a = read_array(path, name)?;
            if a.shape.len() != 3 || a.shape[1] as usize * 3 != n3 || a.shape[2] != 3 {
                return Err(IoError::malformed(
                    "NPZ",
                    name.to_string(),
                    "expected shape (k, vertices, 3)",
                ));
            }
            Ok(a.data
                .chunks_exact(n3)
                .map(|c| c.iter().map(|&x| x as f32).collect())
                .collect())
        };
        let identity = modes("identity_modes")?;
        let expressions = modes("expression_shapes")?;
        let expression_names = read_strings(path, "expression_names")?;
        if expression_names.len() != expressions.len() {
            return Err(IoError::malformed(
                "NPZ",
                "expression_names",
                "one name per expression shape expected",
            ));
        }
        Ok(IctModel {
            neutral,
            landmarks,
            identity,
            expressions,
            expression_names,
        })
    }

    /// The model as it ships with the library: the built-in template (the
    /// ICT neutral face and its landmarks), and the modes of the built-in
    /// prior (all 100 identity modes and the 53 expression shapes, 16-bit;
    /// see `data/template/README.md`) with the shapes' names. It makes the
    /// full `ict_face_only.npz`'s faces to within 0.05 mm (`tests/model.rs`),
    /// so the simulator and the model workflow need no download.
    pub fn built_in() -> Result<IctModel, IoError> {
        const NAMES: &str = include_str!("../../data/template/ict_expression_names.txt");
        let template = crate::register::Template::default_ict().map_err(|e| match e {
            crate::register::TemplateError::Io(e) => e,
            other => IoError::malformed("PLY", "built-in template", other.to_string()),
        })?;
        let prior = super::prior::ShapePrior::default_ict()?;
        let expression_names: Vec<String> = NAMES.lines().map(str::to_string).collect();
        if expression_names.len() != prior.expressions.len() || prior.mean.len() != template.mesh.vertex_count() {
            return Err(IoError::malformed(
                "NPZ",
                "built-in prior",
                "its expressions, names and template disagree",
            ));
        }
        Ok(IctModel {
            neutral: template.mesh,
            landmarks: template.landmarks,
            identity: prior.identity,
            expressions: prior.expressions,
            expression_names,
        })
    }

    /// Blendshape weights (one per expression shape) of a prototypic expression times `intensity`.
    pub fn expression_weights(&self, e: Expression, intensity: f64) -> Vec<f64> {
        let mut w = vec![0.0; self.expressions.len()];
        for &(name, value) in e.blendshapes() {
            let names: Vec<String> = match name.strip_suffix("_LR") {
                Some(base) => vec![format!("{base}_L"), format!("{base}_R")],
                None => vec![name.to_string()],
            };
            for n in names {
                if let Some(i) = self.expression_names.iter().position(|x| *x == n) {
                    w[i] = value * intensity;
                }
            }
        }
        w
    }

    /// The vertex positions of `neutral + Σ identity_k α_k + Σ expression_j β_j`
    /// (missing weights are 0).
    pub fn face(&self, identity: &[f64], expression: &[f64]) -> Vec<Point3<f64>> {
        let mut p: Vec<f64> = self.neutral.positions.iter().flat_map(|q| [q.x, q.y, q.z]).collect();
        for (mode, &a) in self.identity.iter().zip(identity) {
            if a != 0.0 {
                p.iter_mut().zip(mode).for_each(|(x, &m)| *x += a * m as f64);
            }
        }
        for (mode, &b) in self.expressions.iter().zip(expression) {
            if b != 0.0 {
                p.iter_mut().zip(mode).for_each(|(x, &m)| *x += b * m as f64);
            }
        }
        p.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect()
    }

    /// Inter-ocular distance of a face of this model: between the centroids
    /// of landmarks 36-41 and 42-47 (centimetres for the model's own faces).
    pub fn inter_ocular_distance(&self, face: &[Point3<f64>]) -> f64 {
        crate::face::inter_ocular_distance(&self.landmarks.iter().map(|&v| face[v as usize]).collect::<Vec<_>>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_model_has_every_mode_and_the_expressions_names() {
        let m = IctModel::built_in().unwrap();
        assert_eq!((m.identity.len(), m.expressions.len()), (100, 53));
        assert_eq!(m.landmarks.len(), 68);
        // Every prototypic expression finds its blendshapes by name.
        for e in Expression::ALL.into_iter().filter(|&e| e != Expression::Neutral) {
            assert!(m.expression_weights(e, 1.0).iter().any(|&w| w > 0.0), "{e:?}");
        }
        let happy = m.face(&[0.0; 100], &m.expression_weights(Expression::Happy, 1.0));
        assert!(
            happy
                .iter()
                .zip(&m.neutral.positions)
                .any(|(p, q)| (p - q).norm() > 0.1)
        );
    }
}
