// Reference computations through CGAL 5.5's Surface_mesh traversal and kernel.
#pragma once
#include "plain_mesh.hpp"
#include <string>

namespace cgal_ref {
// Builds a CGAL Surface_mesh; returns the number of triangles CGAL refused
// (non-manifold input). All other functions require 0.
std::size_t refused_faces(const PlainMesh& m);
// ½(cot α + cot β) per edge, cotangents from CGAL::Weights::cotangent at the
// vertex opposite each non-border halfedge.
std::vector<EdgeWeight> cotangent_weights(const PlainMesh& m);
// Boundary cycles by walking border halfedges (CGAL's orientation: opposite to the faces).
Loops boundary_cycles(const PlainMesh& m);
std::vector<double> face_areas(const PlainMesh& m);            // PMP::face_area
Vectors face_normals(const PlainMesh& m);                      // PMP::compute_face_normal
Vectors pmp_vertex_normals(const PlainMesh& m);                // PMP::compute_vertex_normals (CGAL's own weighting)
Vectors angle_weighted_vertex_normals(const PlainMesh& m);     // Σ angle · unit face normal over the CGAL fan
}  // namespace cgal_ref

#include <memory>

namespace cgal_ref {
struct Closest {
    std::array<double, 3> point;
    double distance;
    std::size_t face;
};
// CGAL's AABB_tree over the mesh's triangles (a soup: any mesh works), with
// accelerate_distance_queries(). Queries are const and thread-safe.
class AabbTree {
public:
    explicit AabbTree(const PlainMesh& m);
    ~AabbTree();
    Closest closest(const std::array<double, 3>& q) const;  // closest_point_and_primitive
    double distance_to_face(const std::array<double, 3>& q, std::size_t face) const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};
}  // namespace cgal_ref
