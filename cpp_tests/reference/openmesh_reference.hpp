// Reference computations and file I/O through OpenMesh 9.
#pragma once
#include "plain_mesh.hpp"
#include <string>

namespace om_ref {
// Reads a mesh file with OpenMesh (vertex order as OpenMesh stores it).
// Returns false when OpenMesh cannot read it; `skipped` counts faces it dropped.
bool read(const std::string& path, PlainMesh& out, std::size_t* skipped = nullptr);
// Writes with OpenMesh (format by extension), 17 significant digits, binary when asked.
bool write(const std::string& path, const PlainMesh& m, bool binary);
std::size_t refused_faces(const PlainMesh& m);
std::vector<EdgeWeight> cotangent_weights(const PlainMesh& m);  // from OpenMesh's halfedge traversal
Loops boundary_cycles(const PlainMesh& m);                      // OpenMesh boundary halfedges
Vectors face_normals(const PlainMesh& m);                       // update_face_normals
Vectors vertex_normals(const PlainMesh& m);                     // update_vertex_normals: sum of unit face normals
std::vector<double> face_areas(const PlainMesh& m);             // calc_face_area
}  // namespace om_ref
