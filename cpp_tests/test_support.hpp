// Paths of the real data and conversions between morphface meshes and plain arrays.
#pragma once
#include "reference/plain_mesh.hpp"

#include <morphface.hpp>

#include <algorithm>
#include <cmath>
#include <ostream>
#include <cstdlib>
#include <string>
#include <vector>

namespace support {

// ../shared/data beside the project, or $MORPHFACE_DATA.
// The data that ships with the project (data/: template, prior, real scans).
inline std::string bundled_data_dir() { return std::string(MORPHFACE_SOURCE_DIR) + "/data"; }

inline std::string data_dir() {
    if (const char* d = std::getenv("MORPHFACE_DATA")) return d;
    return std::string(MORPHFACE_SOURCE_DIR) + "/../shared/data";
}

struct RealMesh {
    std::string name, path;
};

// The default template (shipped with the project) and every real scan.
inline std::vector<RealMesh> real_meshes() {
    const std::string d = bundled_data_dir() + "/scans/";
    return {{"ict-template", std::string(MORPHFACE_SOURCE_DIR) + "/data/template/ict_neutral.ply"},
            {"james", d + "james/james.obj"},
            {"flame-demo", d + "flame-demo/scan.ply"},
            {"nricp-source", d + "nricp/faceSource.ply"},
            {"nricp-target", d + "nricp/faceTarget.ply"},
            {"nricp-missing", d + "nricp/faceTargetMissing.ply"}};
}

// The real scans only (without the template).
inline std::vector<RealMesh> real_scans() {
    auto all = real_meshes();
    all.erase(all.begin());
    return all;
}

inline void PrintTo(const RealMesh& m, std::ostream* os) { *os << m.name; }

inline PlainMesh to_plain(const morphface::Mesh& m) { return PlainMesh{m.vertices(), m.triangles()}; }

// Loaded and repaired (manifold, so that half-edge libraries accept it).
inline morphface::Mesh load_repaired(const std::string& path) {
    auto m = morphface::Mesh::load(path);
    m.repair();
    return m;
}

// A loop rotated to start at its smallest vertex.
inline std::vector<std::uint32_t> rotate_to_min(std::vector<std::uint32_t> l) {
    std::rotate(l.begin(), std::min_element(l.begin(), l.end()), l.end());
    return l;
}

// Loops in morphface's canonical form: each in face orientation from its
// smallest vertex, sorted by that vertex. `reversed`: the input runs against
// the faces (CGAL's and OpenMesh's border halfedges do).
inline Loops canonical(Loops loops, bool reversed) {
    for (auto& l : loops) {
        if (reversed) std::reverse(l.begin(), l.end());
        l = rotate_to_min(l);
    }
    std::sort(loops.begin(), loops.end(), [](const auto& a, const auto& b) { return a[0] < b[0]; });
    return loops;
}

inline double angle_deg(const std::array<double, 3>& a, const std::array<double, 3>& b) {
    const double cx = a[1] * b[2] - a[2] * b[1], cy = a[2] * b[0] - a[0] * b[2], cz = a[0] * b[1] - a[1] * b[0];
    const double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    return std::atan2(std::sqrt(cx * cx + cy * cy + cz * cz), dot) * 180.0 / 3.14159265358979323846;
}

inline double max_abs_diff(const std::array<double, 3>& a, const std::array<double, 3>& b) {
    return std::max({std::abs(a[0] - b[0]), std::abs(a[1] - b[1]), std::abs(a[2] - b[2])});
}

}  // namespace support
