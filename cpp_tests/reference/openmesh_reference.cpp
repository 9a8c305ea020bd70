#include "openmesh_reference.hpp"

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>

#include <cmath>
#include <stdexcept>

namespace {
struct Traits : public OpenMesh::DefaultTraits {
    using Point = OpenMesh::Vec3d;
    using Normal = OpenMesh::Vec3d;
};
using Mesh = OpenMesh::TriMesh_ArrayKernelT<Traits>;

std::pair<Mesh, std::size_t> build(const PlainMesh& m) {
    Mesh mesh;
    for (const auto& v : m.vertices) mesh.add_vertex(Mesh::Point(v[0], v[1], v[2]));
    std::size_t refused = 0;
    for (const auto& t : m.triangles) {
        auto f = mesh.add_face(mesh.vertex_handle(t[0]), mesh.vertex_handle(t[1]), mesh.vertex_handle(t[2]));
        if (!f.is_valid()) ++refused;
    }
    return {std::move(mesh), refused};
}
Mesh manifold(const PlainMesh& m) {
    auto [mesh, refused] = build(m);
    if (refused != 0) throw std::runtime_error("OpenMesh refused " + std::to_string(refused) + " faces");
    return mesh;
}
std::array<double, 3> arr(const OpenMesh::Vec3d& v) { return {v[0], v[1], v[2]}; }
}  // namespace

namespace om_ref {
bool read(const std::string& path, PlainMesh& out, std::size_t* skipped) {
    Mesh mesh;
    OpenMesh::IO::Options opt;
    if (!OpenMesh::IO::read_mesh(mesh, path, opt)) return false;
    out = PlainMesh{};
    for (auto v : mesh.vertices()) out.vertices.push_back(arr(mesh.point(v)));
    for (auto f : mesh.faces()) {
        std::array<std::uint32_t, 3> t{};
        int k = 0;
        for (auto v : mesh.fv_range(f)) t[k++] = static_cast<std::uint32_t>(v.idx());
        out.triangles.push_back(t);
    }
    if (skipped) *skipped = 0;
    return true;
}

bool write(const std::string& path, const PlainMesh& m, bool binary) {
    Mesh mesh = build(m).first;
    OpenMesh::IO::Options opt;
    if (binary) opt += OpenMesh::IO::Options::Binary;
    return OpenMesh::IO::write_mesh(mesh, path, opt, 17);
}

std::size_t refused_faces(const PlainMesh& m) { return build(m).second; }

std::vector<EdgeWeight> cotangent_weights(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    std::vector<EdgeWeight> out;
    for (auto e : mesh.edges()) {
        double w = 0, mag = 0;
        for (int s = 0; s < 2; ++s) {
            auto h = mesh.halfedge_handle(e, s);
            if (mesh.is_boundary(h)) continue;
            const auto a = mesh.point(mesh.from_vertex_handle(h));
            const auto b = mesh.point(mesh.to_vertex_handle(h));
            const auto c = mesh.point(mesh.to_vertex_handle(mesh.next_halfedge_handle(h)));
            const auto u = a - c, v = b - c;
            const double cot = OpenMesh::dot(u, v) / OpenMesh::cross(u, v).norm();
            w += 0.5 * cot;
            mag += 0.5 * std::abs(cot);
        }
        auto h0 = mesh.halfedge_handle(e, 0);
        std::uint32_t i = mesh.from_vertex_handle(h0).idx(), j = mesh.to_vertex_handle(h0).idx();
        if (i > j) std::swap(i, j);
        out.push_back({i, j, w, mag});
    }
    return out;
}

Loops boundary_cycles(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    Loops loops;
    std::vector<bool> seen(mesh.n_halfedges(), false);
    for (auto h : mesh.halfedges()) {
        if (!mesh.is_boundary(h) || seen[h.idx()]) continue;
        std::vector<std::uint32_t> loop;
        auto g = h;
        do {
            seen[g.idx()] = true;
            loop.push_back(mesh.from_vertex_handle(g).idx());
            g = mesh.next_halfedge_handle(g);
        } while (g != h);
        loops.push_back(loop);
    }
    return loops;
}

Vectors face_normals(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    mesh.request_face_normals();
    mesh.update_face_normals();
    Vectors out;
    for (auto f : mesh.faces()) out.push_back(arr(mesh.normal(f)));
    return out;
}

Vectors vertex_normals(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    mesh.request_face_normals();
    mesh.request_vertex_normals();
    mesh.update_face_normals();
    mesh.update_vertex_normals();
    Vectors out;
    for (auto v : mesh.vertices()) out.push_back(arr(mesh.normal(v)));
    return out;
}

std::vector<double> face_areas(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    std::vector<double> out;
    for (auto f : mesh.faces()) out.push_back(mesh.calc_face_area(f));
    return out;
}
}  // namespace om_ref
