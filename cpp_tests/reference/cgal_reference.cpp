#include "cgal_reference.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/compute_normal.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Weights/utils.h>

#include <cmath>
#include <map>
#include <stdexcept>

namespace PMP = CGAL::Polygon_mesh_processing;
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;
using Vector = K::Vector_3;
using Mesh = CGAL::Surface_mesh<Point>;
using VI = Mesh::Vertex_index;

namespace {
std::pair<Mesh, std::size_t> build(const PlainMesh& m) {
    Mesh mesh;
    for (const auto& v : m.vertices) mesh.add_vertex(Point(v[0], v[1], v[2]));
    std::size_t refused = 0;
    for (const auto& t : m.triangles)
        if (mesh.add_face(VI(t[0]), VI(t[1]), VI(t[2])) == Mesh::null_face()) ++refused;
    return {std::move(mesh), refused};
}
Mesh manifold(const PlainMesh& m) {
    auto [mesh, refused] = build(m);
    if (refused != 0) throw std::runtime_error("CGAL refused " + std::to_string(refused) + " faces");
    return mesh;
}
std::array<double, 3> arr(const Vector& v) { return {v.x(), v.y(), v.z()}; }
}  // namespace

namespace cgal_ref {
std::size_t refused_faces(const PlainMesh& m) { return build(m).second; }

std::vector<EdgeWeight> cotangent_weights(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    std::vector<EdgeWeight> out;
    for (auto e : mesh.edges()) {
        auto h0 = mesh.halfedge(e);
        double w = 0, mag = 0;
        for (auto h : {h0, mesh.opposite(h0)}) {
            if (mesh.is_border(h)) continue;
            const Point& a = mesh.point(mesh.source(h));
            const Point& b = mesh.point(mesh.target(h));
            const Point& c = mesh.point(mesh.target(mesh.next(h)));
            const double cot = CGAL::Weights::cotangent(a, c, b);  // the angle at c
            w += 0.5 * cot;
            mag += 0.5 * std::abs(cot);
        }
        std::uint32_t i = mesh.source(h0), j = mesh.target(h0);
        if (i > j) std::swap(i, j);
        out.push_back({i, j, w, mag});
    }
    return out;
}

Loops boundary_cycles(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    Loops loops;
    std::vector<bool> seen(mesh.number_of_halfedges(), false);
    for (auto h : mesh.halfedges()) {
        if (!mesh.is_border(h) || seen[h.idx()]) continue;
        std::vector<std::uint32_t> loop;
        for (auto g : CGAL::halfedges_around_face(h, mesh)) {
            seen[g.idx()] = true;
            loop.push_back(mesh.source(g));
        }
        loops.push_back(loop);
    }
    return loops;
}

std::vector<double> face_areas(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    std::vector<double> a;
    for (auto f : mesh.faces()) a.push_back(PMP::face_area(f, mesh));
    return a;
}

Vectors face_normals(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    Vectors n;
    for (auto f : mesh.faces()) n.push_back(arr(PMP::compute_face_normal(f, mesh)));
    return n;
}

Vectors pmp_vertex_normals(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    auto vn = mesh.add_property_map<VI, Vector>("v:normal", CGAL::NULL_VECTOR).first;
    PMP::compute_vertex_normals(mesh, vn);
    Vectors out;
    for (auto v : mesh.vertices()) out.push_back(arr(vn[v]));
    return out;
}

Vectors angle_weighted_vertex_normals(const PlainMesh& m) {
    Mesh mesh = manifold(m);
    Vectors out;
    for (auto v : mesh.vertices()) {
        Vector sum = CGAL::NULL_VECTOR;
        for (auto h : CGAL::halfedges_around_target(mesh.halfedge(v), mesh)) {
            if (mesh.is_border(h)) continue;
            // Corner at v of face(h): edges to the previous and next vertices.
            const Point& p = mesh.point(v);
            const Vector u = mesh.point(mesh.source(h)) - p;
            const Vector w = mesh.point(mesh.target(mesh.next(h))) - p;
            const Vector cross = CGAL::cross_product(u, w);
            const double len = std::sqrt(cross.squared_length());
            if (len == 0) continue;
            // cross(u, w) with u = previous, w = next points against the face normal.
            const double angle = std::atan2(len, u * w);
            const Vector fn = PMP::compute_face_normal(mesh.face(h), mesh);
            sum = sum + angle * fn;
        }
        const double len = std::sqrt(sum.squared_length());
        out.push_back(len > 0 ? arr(sum / len) : std::array<double, 3>{0, 0, 0});
    }
    return out;
}
}  // namespace cgal_ref

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>

namespace cgal_ref {
using Triangle = K::Triangle_3;
using TriIt = std::vector<Triangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<K, TriIt>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

struct AabbTree::Impl {
    std::vector<Triangle> triangles;
    std::unique_ptr<Tree> tree;
};

AabbTree::AabbTree(const PlainMesh& m) : impl_(std::make_unique<Impl>()) {
    for (const auto& t : m.triangles) {
        auto p = [&](int k) { return Point(m.vertices[t[k]][0], m.vertices[t[k]][1], m.vertices[t[k]][2]); };
        impl_->triangles.emplace_back(p(0), p(1), p(2));
    }
    impl_->tree = std::make_unique<Tree>(impl_->triangles.begin(), impl_->triangles.end());
    impl_->tree->accelerate_distance_queries();
}
AabbTree::~AabbTree() = default;

Closest AabbTree::closest(const std::array<double, 3>& q) const {
    const Point p(q[0], q[1], q[2]);
    const auto [point, primitive] = impl_->tree->closest_point_and_primitive(p);
    const auto face = static_cast<std::size_t>(primitive - impl_->triangles.begin());
    return {{point.x(), point.y(), point.z()}, std::sqrt(CGAL::squared_distance(p, point)), face};
}

double AabbTree::distance_to_face(const std::array<double, 3>& q, std::size_t face) const {
    return std::sqrt(CGAL::squared_distance(Point(q[0], q[1], q[2]), impl_->triangles[face]));
}
}  // namespace cgal_ref
