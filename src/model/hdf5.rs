//! The Basel Face Model 2017 / statismo HDF5 layout (format version 0.9),
//! so that models move between this library, Scalismo and statismo users.
//! Built with the cargo feature `hdf5` (Debian: `libhdf5-dev`).
//!
//! | path | shape | meaning |
//! |---|---|---|
//! | `/shape/model/mean` | (3n,) f32 | mean neutral face, x y z per vertex |
//! | `/shape/model/pcaBasis` | (3n, k) f32 | orthonormal columns |
//! | `/shape/model/pcaVariance` | (k,) f32 | variance per column |
//! | `/shape/model/noiseVariance` | scalar f32 | PPCA noise variance |
//! | `/shape/representer/points` | (3, n) f32 | the mean's points, one per column |
//! | `/shape/representer/cells` | (3, f) u32 | triangles, one per column |
//! | `/expression/model/...`, `/expression/representer/...` | as above | expression offsets (mean offset, basis, variances) |
//! | `/color/model/...`, `/color/representer/...` | as above | vertex colour, RGB in [0, 1]: the model's colour PCA, or for a model without colour a uniform grey with no components |
//! | `/version/majorVersion`, `/version/minorVersion` | scalar i32 | 0, 9 |
//! | `/metadata/morphface/landmarks` | (l,) i32 | this library's landmark vertices |
//!
//! `/metadata/morphface` also carries the attributes `provenance`,
//! `expression_labels` (one per line) and `colour` (`"none"` when the grey
//! colour model stands in for a model without colour, which then imports
//! without one). Files from elsewhere without an expression group import
//! with an empty expression subspace; without this library's metadata,
//! with no landmarks; their colour model, when they have one, is read.

use super::morphable::{ModelError, MorphableModel, Subspace};
use crate::io::IoError;
use h5::types::VarLenUnicode;
use hdf5_metno as h5;
use std::path::Path;

fn h5_error(path: &Path, what: &str, e: h5::Error) -> ModelError {
    ModelError::Io(IoError::malformed(
        "HDF5",
        format!("{}:{what}", path.display()),
        e.to_string(),
    ))
}

/// Writes `model` as a BFM 2017 / statismo file (atomically: written beside
/// the target and renamed into place).
pub fn export_bfm2017(model: &MorphableModel, path: impl AsRef<Path>) -> Result<(), ModelError> {
    model.validate()?;
    let path = path.as_ref();
    let tmp = path.with_extension(format!(
        "{}.partial",
        path.extension().and_then(|e| e.to_str()).unwrap_or("h5")
    ));
    let result = write_file(model, &tmp);
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|source| {
            ModelError::Io(IoError::Os {
                path: path.to_path_buf(),
                source,
            })
        }),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn write_file(model: &MorphableModel, path: &Path) -> Result<(), ModelError> {
    let err = |what: &str| {
        let what = what.to_string();
        move |e: h5::Error| h5_error(path, &what, e)
    };
    let file = h5::File::create(path).map_err(err("create"))?;
    let n = model.vertex_count();
    let points: Vec<f32> = (0..3)
        .flat_map(|c| (0..n).map(move |v| (c, v)))
        .map(|(c, v)| model.identity.mean[3 * v + c] as f32)
        .collect();
    let cells: Vec<u32> = (0..3).flat_map(|c| model.triangles.iter().map(move |t| t[c])).collect();
    for (name, sub) in [("shape", &model.identity), ("expression", &model.expression)] {
        let group = file.create_group(name).map_err(err(name))?;
        write_subspace(&group, sub, path)?;
        write_representer(&group, &points, &cells, n, model.triangles.len(), path)?;
    }
    // Every BFM 2017 file has a colour model, and readers (eos's conversion
    // recipe, Scalismo-faces, the Basel viewer) open it unconditionally. A
    // model without colour gets a uniform mid grey (RGB in [0, 1]) with no
    // components, which draws the same for every coefficient vector.
    let grey = Subspace::empty(vec![NO_COLOUR; 3 * n]);
    let colour = model.colour.as_ref().unwrap_or(&grey);
    let group = file.create_group("color").map_err(err("color"))?;
    write_subspace(&group, colour, path)?;
    let representer = write_representer(&group, &points, &cells, n, model.triangles.len(), path)?;
    write_text_attr(&representer, "colorspace", "RGB", path)?;
    let version = file.create_group("version").map_err(err("version"))?;
    for (key, value) in [("majorVersion", 0i32), ("minorVersion", 9)] {
        version
            .new_dataset::<i32>()
            .shape(())
            .create(key)
            .and_then(|ds| ds.write_scalar(&value))
            .map_err(err(key))?;
    }
    let meta = file
        .create_group("metadata")
        .and_then(|g| g.create_group("morphface"))
        .map_err(err("metadata"))?;
    let lm: Vec<i32> = model.landmarks.iter().map(|&v| v as i32).collect();
    meta.new_dataset::<i32>()
        .shape(lm.len())
        .create("landmarks")
        .and_then(|ds| ds.write_raw(&lm))
        .map_err(err("landmarks"))?;
    for (key, value) in [
        ("provenance", model.provenance.clone()),
        ("expression_labels", model.expression_labels.join("\n")),
        (
            "colour",
            if model.colour.is_some() { "pca" } else { "none" }.to_string(),
        ),
    ] {
        write_text_attr(&meta, key, &value, path)?;
    }
    file.close().map_err(err("close"))?;
    Ok(())
}

/// The grey of the colour model written for models without colour.
const NO_COLOUR: f64 = 0.7;

fn write_text_attr(location: &h5::Location, key: &str, value: &str, path: &Path) -> Result<(), ModelError> {
    let text: VarLenUnicode = value
        .parse()
        .map_err(|e| ModelError::Invalid(format!("{key} cannot be stored as HDF5 text: {e:?}")))?;
    location
        .new_attr::<VarLenUnicode>()
        .shape(())
        .create(key)
        .and_then(|a| a.write_scalar(&text))
        .map_err(|e| h5_error(path, key, e))
}

/// `group/model`: mean, pcaBasis (row-major (d, k)), pcaVariance, noiseVariance.
fn write_subspace(group: &h5::Group, sub: &Subspace, path: &Path) -> Result<(), ModelError> {
    let err = |what: &str| {
        let what = what.to_string();
        move |e: h5::Error| h5_error(path, &what, e)
    };
    let m = group.create_group("model").map_err(err("model"))?;
    let d = sub.dimension();
    let k = sub.components();
    let mean: Vec<f32> = sub.mean.iter().map(|&x| x as f32).collect();
    m.new_dataset::<f32>()
        .shape(d)
        .create("mean")
        .and_then(|ds| ds.write_raw(&mean))
        .map_err(err("mean"))?;
    // Row-major (3n, k): element (i, j) is direction j's coordinate i.
    let mut basis = vec![0f32; d * k];
    for j in 0..k {
        for (i, &u) in sub.direction(j).iter().enumerate() {
            basis[i * k + j] = u as f32;
        }
    }
    m.new_dataset::<f32>()
        .shape((d, k))
        .create("pcaBasis")
        .and_then(|ds| ds.write_raw(&basis))
        .map_err(err("pcaBasis"))?;
    let var: Vec<f32> = sub.variances.iter().map(|&x| x as f32).collect();
    m.new_dataset::<f32>()
        .shape(k)
        .create("pcaVariance")
        .and_then(|ds| ds.write_raw(&var))
        .map_err(err("pcaVariance"))?;
    m.new_dataset::<f32>()
        .shape(())
        .create("noiseVariance")
        .and_then(|ds| ds.write_scalar(&(sub.noise_variance as f32)))
        .map_err(err("noiseVariance"))?;
    Ok(())
}

/// `group/representer`: the mean face's points (3, n) and cells (3, f).
fn write_representer(
    group: &h5::Group,
    points: &[f32],
    cells: &[u32],
    n: usize,
    f: usize,
    path: &Path,
) -> Result<h5::Group, ModelError> {
    let err = |what: &str| {
        let what = what.to_string();
        move |e: h5::Error| h5_error(path, &what, e)
    };
    let r = group.create_group("representer").map_err(err("representer"))?;
    r.new_dataset::<f32>()
        .shape((3, n))
        .create("points")
        .and_then(|ds| ds.write_raw(points))
        .map_err(err("points"))?;
    r.new_dataset::<u32>()
        .shape((3, f))
        .create("cells")
        .and_then(|ds| ds.write_raw(cells))
        .map_err(err("cells"))?;
    for (key, value) in [("datasetType", "POLYGON_MESH"), ("name", "morphface")] {
        write_text_attr(&r, key, value, path)?;
    }
    Ok(r)
}

/// Reads a BFM 2017 / statismo file (this library's or another's).
pub fn import_bfm2017(path: impl AsRef<Path>) -> Result<MorphableModel, ModelError> {
    let path = path.as_ref();
    let err = |what: &str| {
        let what = what.to_string();
        move |e: h5::Error| h5_error(path, &what, e)
    };
    let bad =
        |what: &str, m: String| ModelError::Io(IoError::malformed("HDF5", format!("{}:{what}", path.display()), m));
    // A missing or unreadable file is an OS error, as for every other format
    // (HDF5's own message would call it malformed).
    std::fs::File::open(path).map_err(|source| {
        ModelError::Io(IoError::Os {
            path: path.to_path_buf(),
            source,
        })
    })?;
    let file = h5::File::open(path).map_err(err("open"))?;
    let read_subspace = |name: &str| -> Result<Subspace, ModelError> {
        let ds = |key: &str| {
            file.dataset(&format!("{name}/model/{key}"))
                .map_err(err(&format!("{name}/model/{key}")))
        };
        let mean: Vec<f64> = ds("mean")?.read_raw::<f64>().map_err(err("mean"))?;
        let basis_ds = ds("pcaBasis")?;
        let shape = basis_ds.shape();
        let d = mean.len();
        if shape.len() != 2 || shape[0] != d {
            return Err(bad(
                &format!("{name}/model/pcaBasis"),
                format!("shape {shape:?}, expected ({d}, k)"),
            ));
        }
        let k = shape[1];
        let raw: Vec<f64> = basis_ds.read_raw::<f64>().map_err(err("pcaBasis"))?;
        let mut basis = vec![0.0; d * k];
        for i in 0..d {
            for j in 0..k {
                basis[j * d + i] = raw[i * k + j];
            }
        }
        let variances: Vec<f64> = ds("pcaVariance")?.read_raw::<f64>().map_err(err("pcaVariance"))?;
        if variances.len() != k {
            return Err(bad(
                &format!("{name}/model/pcaVariance"),
                format!("{} variances for {k} components", variances.len()),
            ));
        }
        let noise = ds("noiseVariance")?
            .read_raw::<f64>()
            .map_err(err("noiseVariance"))?
            .first()
            .copied()
            .unwrap_or(0.0);
        let mut s = Subspace {
            mean,
            basis,
            variances,
            noise_variance: noise,
        };
        s.orthonormalise()?;
        Ok(s)
    };
    let identity = read_subspace("shape")?;
    let d = identity.dimension();
    let expression = if file.group("expression").is_ok() {
        read_subspace("expression")?
    } else {
        Subspace::empty(vec![0.0; d])
    };
    let cells_ds = file
        .dataset("shape/representer/cells")
        .map_err(err("shape/representer/cells"))?;
    let shape = cells_ds.shape();
    if shape.len() != 2 || shape[0] != 3 {
        return Err(bad(
            "shape/representer/cells",
            format!("shape {shape:?}, expected (3, f)"),
        ));
    }
    let cells: Vec<u32> = cells_ds.read_raw::<u32>().map_err(err("cells"))?;
    let f = shape[1];
    let triangles = (0..f).map(|t| [cells[t], cells[f + t], cells[2 * f + t]]).collect();
    let meta = file.group("metadata/morphface").ok();
    let landmarks = match &meta {
        Some(m) => m
            .dataset("landmarks")
            .and_then(|ds| ds.read_raw::<i64>())
            .map_err(err("landmarks"))?
            .into_iter()
            .map(|v| u32::try_from(v).map_err(|_| bad("landmarks", format!("{v} is not a vertex index"))))
            .collect::<Result<Vec<u32>, ModelError>>()?,
        None => Vec::new(),
    };
    let text = |key: &str| -> String {
        meta.as_ref()
            .and_then(|m| m.attr(key).ok())
            .and_then(|a| a.read_scalar::<VarLenUnicode>().ok())
            .map(|s| s.as_str().to_string())
            .unwrap_or_default()
    };
    let labels = text("expression_labels");
    let colour = if text("colour") != "none" && file.group("color").is_ok() {
        let c = read_subspace("color")?;
        if c.dimension() != d {
            return Err(bad(
                "color/model/mean",
                format!("{} values, the shape mean {d}", c.dimension()),
            ));
        }
        Some(c)
    } else {
        None
    };
    let provenance = text("provenance");
    let model = MorphableModel {
        identity,
        expression,
        triangles,
        landmarks,
        expression_labels: labels.lines().map(str::to_string).collect(),
        provenance: if provenance.is_empty() {
            format!("imported from {}", path.display())
        } else {
            provenance
        },
        colour,
    };
    model.validate()?;
    Ok(model)
}
