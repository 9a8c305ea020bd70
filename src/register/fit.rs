//! Stage 5: the non-rigid fit, Gauss-Newton over the stiffness schedule
//! (eq. 7-10 for [`Method::Laplacian`], Amberg's optimal step for
//! [`Method::Nicp`]).

use super::constraints::{Constraints, Targets};
use super::nicp::Nicp;
use super::options::{Method, RegistrationOptions, Schedule};
use super::template::Template;
use super::{IterationLog, RegisterError, Timings};
use crate::linalg::{SolveError, SpdSolver};
use crate::mesh::TriMesh;
use crate::mesh::deformation::{NormalColumn, SmoothnessGram, normal_column};
use crate::mesh::geometry::{NormalWeighting, vertex_normals};
use crate::mesh::resample::mean_edge_length_estimate;
use crate::schedule::{geometric, linear, progress};
use crate::spatial::SurfaceIndex;
use crate::spatial::correspondence::{self, Correspondence, DistanceLimit, RobustWeight, Status, Target};
use nalgebra::{Point3, Vector3};
use sprs::CsMat;
use std::time::Instant;

/// NICP's stiffness relative to the Laplacian method's for the same schedule:
/// its 12 unknowns per vertex need a stiffer map field.
const NICP_STIFFNESS_SCALE: f64 = 1000.0;

/// The smoothness operator of the Laplacian method, fixed for the whole fit.
pub struct Smoothness {
    /// `DᵀD`, D the difference of deformation gradients across edges, over
    /// the unknowns `[v; n̄]`; its pattern holds the whole diagonal.
    pub dtd: CsMat<f64>,
    /// Position of each diagonal entry in `dtd`'s values.
    diagonal: Vec<usize>,
}

impl Smoothness {
    /// The operator at `start` (the template's topology at the start shape),
    /// on the pattern `gram` built for that topology.
    pub fn new(gram: &SmoothnessGram, start: &TriMesh) -> Result<Smoothness, RegisterError> {
        Ok(Smoothness {
            dtd: gram.values(start).map_err(RegisterError::Template)?,
            diagonal: gram.diagonal().to_vec(),
        })
    }
}

/// What the Laplacian method's system needs from the template's topology
/// alone, made before the start shape is known: the pattern of `DᵀD` and
/// the fill-reducing analysis of the system on it (`None` if it failed: the
/// fit then analyses the matrix itself and reports why it fails).
pub struct SystemPlan {
    pub gram: SmoothnessGram,
    pub solver: Option<SpdSolver>,
}

impl SystemPlan {
    pub fn new(mesh: &TriMesh) -> Result<SystemPlan, RegisterError> {
        let gram = SmoothnessGram::new(mesh).map_err(RegisterError::Template)?;
        let solver = SpdSolver::analyse(&gram.pattern()).ok();
        Ok(SystemPlan { gram, solver })
    }
}

/// What the fit holds the template to.
pub struct FitProblem<'a> {
    pub template: &'a Template,
    /// The scan, prepared.
    pub scan: &'a SurfaceIndex,
    /// In the template's landmark order, NaN where missing.
    pub scan_landmarks: &'a [Point3<f64>],
    /// Landmarks the alignment kept; the others do not pull.
    pub inliers: &'a [bool],
    /// The start shape: the back-of-head shell holds to it.
    pub start: &'a [Point3<f64>],
    /// Factor on the schedule's landmark weights ([`super::start::StartShape::landmark_trust`]).
    pub landmark_trust: f64,
    /// Mean template edge in scan units.
    pub edge: f64,
    pub constraints: &'a Constraints,
    pub options: &'a RegistrationOptions,
    pub schedule: &'a Schedule,
}

/// The fitted vertices, with the last iteration's correspondences.
pub struct Fitted {
    pub positions: Vec<Point3<f64>>,
    pub correspondences: Option<Vec<Correspondence>>,
    pub log: Vec<IterationLog>,
}

/// Fits `mesh` (at the start shape) to the scan, calling `tick` after every
/// iteration (an error from it stops the fit). `analysed`: the system's
/// analysis from [`SystemPlan`], when it was made beforehand.
pub fn fit(
    problem: &FitProblem,
    mesh: &TriMesh,
    smoothness: &Smoothness,
    analysed: Option<SpdSolver>,
    timings: &mut Timings,
    tick: &mut dyn FnMut() -> Result<(), RegisterError>,
) -> Result<Fitted, RegisterError> {
    let FitProblem {
        template,
        scan,
        scan_landmarks,
        inliers,
        start,
        landmark_trust,
        edge,
        constraints,
        options,
        schedule,
    } = *problem;
    let (n, f) = (mesh.vertex_count(), mesh.triangle_count());
    let mut v = mesh.positions.clone();
    let mut solver = analysed;
    let mut nicp = Nicp::new(mesh, edge);
    let mut nicp_x = Nicp::identity(n);
    let mut log = Vec::new();
    let stages = schedule.stiffness.len();
    let mut current = mesh.clone();
    let mut previous: Option<Vec<Correspondence>> = None;
    let mut scan_to_template = ScanToTemplate::new(scan, edge, schedule.scan_to_template);
    for (stage, &alpha) in schedule.stiffness.iter().enumerate() {
        let s = progress(stage, stages);
        let gamma = geometric(schedule.landmark_weight, s) * landmark_trust;
        let limit = linear(options.distance_limit, s);
        let mut rules = options.rules.clone();
        rules.max_distance = Some(DistanceLimit::EdgeMultiple(limit));
        if schedule.robust_scale > 0.0 {
            rules.robust = Some(RobustWeight::GemanMcClure {
                scale: schedule.robust_scale * edge,
            });
        }
        // Per-vertex weights of the stage's factorisation (see below).
        let mut slot: Vec<f64> = Vec::new();
        let mut factorised_stage = false;
        for _ in 0..schedule.iterations_per_stage {
            let t = Instant::now();
            current.positions.clone_from(&v);
            let normals = vertex_normals(&current, NormalWeighting::Angle);
            let (corr, report) = correspondence::find_hinted(
                &v,
                &normals,
                &Target::Surface(scan),
                &rules,
                edge,
                None,
                previous.as_deref(),
            );
            timings.correspondences += t.elapsed().as_secs_f64();
            if report.accepted == 0 && stage == 0 {
                return Err(RegisterError::AllCorrespondencesRejected {
                    no_target: report.no_target,
                    boundary: report.boundary,
                    normal: report.normal,
                    distance: report.distance,
                    crossing: report.crossing,
                });
            }
            // Weights and targets per vertex (data + landmarks + constraints).
            let mut targets = Targets::new(n);
            for (i, c) in corr.iter().enumerate() {
                if c.status == Status::Accepted {
                    targets.add(i, c.weight, &c.target);
                } else if constraints.back[i] {
                    targets.add(i, constraints.weight, &start[i]);
                }
            }
            for (l, &vtx) in template.landmarks.iter().enumerate() {
                let q = scan_landmarks[l];
                if vtx != u32::MAX && q.iter().all(|x| x.is_finite()) && inliers[l] {
                    targets.add(vtx as usize, gamma, &q);
                }
            }
            constraints.add_boundary_targets(template, &v, limit * edge, &mut targets);
            if let Some(reverse) = scan_to_template.as_mut() {
                let t = Instant::now();
                reverse.add_targets(&current, &normals, &rules, limit * edge, &mut targets);
                timings.correspondences += t.elapsed().as_secs_f64();
            }
            // One factorisation per stage, with the weights of its first
            // iteration. Later iterations keep each vertex's total weight:
            // a larger new weight is capped, and what a smaller one leaves
            // goes to a fallback target (the start shape on the back of the
            // head, else the current position: a proximal term, zero at a
            // fixed point).
            if !factorised_stage {
                slot.clone_from(&targets.weight);
            } else {
                for i in 0..n {
                    let w = targets.weight[i];
                    if w > slot[i] {
                        targets.weighted_sum[i] *= slot[i] / w;
                        targets.weight[i] = slot[i];
                    } else if slot[i] > w {
                        let fallback = if constraints.back[i] { start[i] } else { v[i] };
                        targets.add(i, slot[i] - w, &fallback);
                    }
                }
            }
            let Targets {
                weight: w,
                weighted_sum: target,
            } = &targets;
            let new_v = match options.method {
                Method::Laplacian => {
                    // ñ: the current triangles' normal columns.
                    let cols: Vec<Vector3<f64>> = (0..f)
                        .map(|t| normal_column(&current.triangle_points(t), NormalColumn::SqrtDoubleArea))
                        .collect();
                    // A = α ē² DᵀD + diag([w + ε; β]); ε keeps A definite where nothing pins a vertex.
                    let eps = 1e-6 * alpha;
                    if !factorised_stage {
                        // The pattern (DᵀD's, which holds the diagonal) is fixed: one symbolic analysis.
                        let mut a_mat = smoothness.dtd.map(|x| x * alpha * edge * edge);
                        let values = a_mat.data_mut();
                        for (i, &d) in smoothness.diagonal.iter().enumerate() {
                            values[d] += if i < n { w[i] + eps } else { options.normal_weight };
                        }
                        let t = Instant::now();
                        match solver.as_mut().map(|s| s.refactorise(&a_mat)) {
                            None | Some(Err(SolveError::PatternChanged)) => solver = Some(SpdSolver::new(&a_mat)?),
                            Some(r) => r?,
                        }
                        factorised_stage = true;
                        timings.factorisation += t.elapsed().as_secs_f64();
                    }
                    let t = Instant::now();
                    let mut rhs = vec![0.0; 3 * (n + f)];
                    for c in 0..3 {
                        let col = &mut rhs[c * (n + f)..(c + 1) * (n + f)];
                        for i in 0..n {
                            col[i] = target[i][c] + eps * v[i][c];
                        }
                        for t in 0..f {
                            col[n + t] = options.normal_weight * cols[t][c];
                        }
                    }
                    solver.as_ref().expect("factorised").solve_in_place(&mut rhs, 3);
                    timings.solves += t.elapsed().as_secs_f64();
                    (0..n)
                        .map(|i| Point3::new(rhs[i], rhs[(n + f) + i], rhs[2 * (n + f) + i]))
                        .collect::<Vec<_>>()
                }
                Method::Nicp => {
                    let t = Instant::now();
                    let new_v = nicp.step(
                        NICP_STIFFNESS_SCALE * alpha * edge * edge,
                        w,
                        target,
                        !factorised_stage,
                        &mut nicp_x,
                    )?;
                    factorised_stage = true;
                    timings.factorisation += t.elapsed().as_secs_f64();
                    new_v
                }
            };
            let mut max_move: f64 = 0.0;
            for (i, &p) in new_v.iter().enumerate() {
                if !p.iter().all(|x| x.is_finite()) {
                    return Err(RegisterError::Diverged { stage });
                }
                max_move = max_move.max((p - v[i]).norm());
                v[i] = p;
            }
            previous = Some(corr);
            log.push(IterationLog {
                stage,
                stiffness: alpha,
                accepted: report.accepted,
                mean_distance: report.mean_accepted_distance,
                max_move,
            });
            tick()?;
            if max_move < 1e-3 * edge {
                break;
            }
        }
    }
    Ok(Fitted {
        positions: v,
        correspondences: previous,
        log,
    })
}

/// The scan-to-template data term: each scan point pulls the closest point
/// of the current template surface, the pull shared by that triangle's
/// vertices in proportion to its barycentric coordinates (a diagonal term,
/// so the stage's factorisation serves it; at a fixed point the shared
/// pull is the point's own).
struct ScanToTemplate {
    /// Scan points used (a stride over the scan's vertices where it is much
    /// denser than the template), with their normals.
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    /// The template triangle each point met last time (the search's hint).
    hints: Vec<u32>,
    /// Weight per point: the relative weight times the point's share of
    /// scan area over a template vertex's.
    weight: f64,
}

impl ScanToTemplate {
    /// `None` when `relative_weight` is 0 (the term is off).
    fn new(scan: &SurfaceIndex, edge: f64, relative_weight: f64) -> Option<ScanToTemplate> {
        let mesh = scan.mesh();
        let scan_edge = mean_edge_length_estimate(mesh);
        if !(relative_weight > 0.0 && scan_edge > 0.0 && edge > 0.0) {
            return None;
        }
        // About one point per template vertex is enough (facebench dev: 1.950
        // against 1.948 mm with two, at 2/3 of the cost); a denser scan is strided.
        let per_vertex = (edge / scan_edge).powi(2);
        let stride = (per_vertex.floor() as usize).max(1);
        let normals = vertex_normals(mesh, NormalWeighting::Angle);
        // Unreferenced vertices have a zero normal: they are no surface.
        let (points, normals): (Vec<_>, Vec<_>) = (0..mesh.vertex_count())
            .step_by(stride)
            .filter(|&k| normals[k] != Vector3::zeros())
            .map(|k| (mesh.positions[k], normals[k]))
            .unzip();
        Some(ScanToTemplate {
            hints: vec![u32::MAX; points.len()],
            weight: relative_weight * stride as f64 / per_vertex,
            points,
            normals,
        })
    }

    /// Adds the pulls on `current` (vertex normals `normals`) of the points
    /// within `limit` whose closest point is inside the template (not on a
    /// boundary: scan beyond the template's neck or in its eye holes has
    /// nothing to pull) and faces the same way (within the rules' normal
    /// angle), weighted by the rules' robust weight.
    fn add_targets(
        &mut self,
        current: &TriMesh,
        normals: &[Vector3<f64>],
        rules: &correspondence::CorrespondenceRules,
        limit: f64,
        targets: &mut Targets,
    ) {
        let Ok(index) = SurfaceIndex::new(current) else {
            return;
        };
        let hits = index.closest_points_hinted(&self.points, limit, &self.hints);
        let cos_limit = rules.max_normal_angle_deg.map_or(-1.0, |a| a.to_radians().cos());
        for (k, hit) in hits.iter().enumerate() {
            let Some(hit) = hit else { continue };
            self.hints[k] = hit.triangle;
            if index.is_on_boundary(hit) {
                continue;
            }
            let triangle = current.triangles[hit.triangle as usize];
            let normal: Vector3<f64> = (0..3).map(|j| normals[triangle[j] as usize] * hit.barycentric[j]).sum();
            let length = normal.norm();
            if length == 0.0 || normal.dot(&self.normals[k]) < cos_limit * length {
                continue;
            }
            let residual = self.points[k] - hit.point;
            let w = self.weight * rules.robust.map_or(1.0, |r| r.weight(hit.distance));
            for (j, &vertex) in triangle.iter().enumerate() {
                let vertex = vertex as usize;
                targets.add(vertex, w * hit.barycentric[j], &(current.positions[vertex] + residual));
            }
        }
    }
}
