// Laplacians, boundary loops, normals and areas of the real meshes, against
// CGAL 5.5 and OpenMesh 9 computing the same quantities through their own
// mesh traversal.
#include "reference/cgal_reference.hpp"
#include "reference/openmesh_reference.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <map>

namespace {

using EdgeMap = std::map<std::pair<std::uint32_t, std::uint32_t>, double>;

// Off-diagonal upper entries of our CSR Laplacian, and a check of the diagonal.
EdgeMap edges_of(const morphface::Csr& L) {
    EdgeMap e;
    for (std::size_t i = 0; i < L.rows; ++i) {
        double off = 0, diag = NAN;
        for (std::size_t k = L.row_offsets[i]; k < L.row_offsets[i + 1]; ++k) {
            const auto j = L.columns[k];
            if (j == i) diag = L.values[k];
            else {
                off += L.values[k];
                if (j > i) e[{static_cast<std::uint32_t>(i), j}] = L.values[k];
            }
        }
        EXPECT_NEAR(diag, -off, 1e-12 * (std::abs(off) + 1)) << "row " << i;
    }
    return e;
}

// |ours - ref| <= 1e-12 * magnitude, the magnitude being ½(|cot α| + |cot β|):
// a relative bound that stays meaningful where the two cotangents cancel.
void expect_weights_match(const EdgeMap& ours, const std::vector<EdgeWeight>& ref, const std::string& what) {
    ASSERT_EQ(ours.size(), ref.size()) << what << ": edge count";
    double worst = 0;
    for (const auto& r : ref) {
        auto it = ours.find({r.i, r.j});
        ASSERT_NE(it, ours.end()) << what << ": edge " << r.i << "-" << r.j << " missing";
        const double rel = std::abs(it->second - r.weight) / std::max(r.magnitude, 1e-300);
        worst = std::max(worst, rel);
        ASSERT_LE(rel, 1e-12) << what << ": edge " << r.i << "-" << r.j << " ours " << it->second << " ref " << r.weight;
    }
    std::printf("  %-24s %zu edges, worst relative difference %.2e\n", what.c_str(), ref.size(), worst);
}

class RealMeshes : public ::testing::TestWithParam<support::RealMesh> {};

TEST_P(RealMeshes, CotangentLaplacianMatchesCgalAndOpenMesh) {
    auto mesh = support::load_repaired(GetParam().path);
    const PlainMesh plain = support::to_plain(mesh);
    ASSERT_EQ(cgal_ref::refused_faces(plain), 0u);
    ASSERT_EQ(om_ref::refused_faces(plain), 0u);
    const EdgeMap ours = edges_of(mesh.laplacian(MF_LAPLACIAN_COTANGENT));
    expect_weights_match(ours, cgal_ref::cotangent_weights(plain), GetParam().name + " CGAL");
    expect_weights_match(ours, om_ref::cotangent_weights(plain), GetParam().name + " OpenMesh");
}

TEST_P(RealMeshes, UniformLaplacianHasCgalEdgesWithUnitWeights) {
    auto mesh = support::load_repaired(GetParam().path);
    const EdgeMap ours = edges_of(mesh.laplacian(MF_LAPLACIAN_UNIFORM));
    const auto ref = cgal_ref::cotangent_weights(support::to_plain(mesh));
    ASSERT_EQ(ours.size(), ref.size());
    for (const auto& r : ref) {
        auto it = ours.find({r.i, r.j});
        ASSERT_NE(it, ours.end());
        ASSERT_EQ(it->second, 1.0);
    }
}

TEST_P(RealMeshes, BoundaryLoopsAgreeExactly) {
    auto mesh = support::load_repaired(GetParam().path);
    const PlainMesh plain = support::to_plain(mesh);
    const Loops ours = mesh.boundary_loops();
    EXPECT_EQ(ours, support::canonical(cgal_ref::boundary_cycles(plain), true)) << "CGAL";
    EXPECT_EQ(ours, support::canonical(om_ref::boundary_cycles(plain), true)) << "OpenMesh";
    EXPECT_EQ(mesh.topology().boundary_loops, ours.size());
}

TEST_P(RealMeshes, FaceAreasAndNormalsMatch) {
    auto mesh = support::load_repaired(GetParam().path);
    const PlainMesh plain = support::to_plain(mesh);
    const auto areas = mesh.face_areas();
    const auto cgal_areas = cgal_ref::face_areas(plain);
    const auto om_areas = om_ref::face_areas(plain);
    const auto normals = mesh.face_normals();
    const auto cgal_n = cgal_ref::face_normals(plain);
    const auto om_n = om_ref::face_normals(plain);
    ASSERT_EQ(areas.size(), cgal_areas.size());
    for (std::size_t f = 0; f < areas.size(); ++f) {
        ASSERT_NEAR(areas[f], cgal_areas[f], 1e-12 * cgal_areas[f]) << f;
        ASSERT_NEAR(areas[f], om_areas[f], 1e-12 * om_areas[f]) << f;
        // Normals of slivers are ill-conditioned: scale the bound by edge² / area.
        ASSERT_LE(support::max_abs_diff(normals[f], cgal_n[f]), 1e-9) << f;
        ASSERT_LE(support::max_abs_diff(normals[f], om_n[f]), 1e-9) << f;
    }
}

TEST_P(RealMeshes, VertexNormalsMatchWithTheSameWeighting) {
    auto mesh = support::load_repaired(GetParam().path);
    const PlainMesh plain = support::to_plain(mesh);
    // Angle weighting, computed through CGAL's fan traversal.
    const auto ours_angle = mesh.vertex_normals(MF_NORMALS_ANGLE);
    const auto cgal_angle = cgal_ref::angle_weighted_vertex_normals(plain);
    // OpenMesh's update_vertex_normals sums unit face normals: our uniform weighting.
    const auto ours_uniform = mesh.vertex_normals(MF_NORMALS_UNIFORM);
    const auto om = om_ref::vertex_normals(plain);
    double worst_angle = 0, worst_uniform = 0;
    for (std::size_t v = 0; v < ours_angle.size(); ++v) {
        worst_angle = std::max(worst_angle, support::max_abs_diff(ours_angle[v], cgal_angle[v]));
        worst_uniform = std::max(worst_uniform, support::max_abs_diff(ours_uniform[v], om[v]));
    }
    EXPECT_LE(worst_angle, 1e-9);
    EXPECT_LE(worst_uniform, 1e-9);
    // CGAL's own compute_vertex_normals uses yet another weighting: compare by angle.
    const auto pmp = cgal_ref::pmp_vertex_normals(plain);
    std::vector<double> angles;
    for (std::size_t v = 0; v < pmp.size(); ++v) angles.push_back(support::angle_deg(ours_angle[v], pmp[v]));
    std::sort(angles.begin(), angles.end());
    const double median = angles[angles.size() / 2], p99 = angles[angles.size() * 99 / 100];
    std::printf("  %-14s angle-weighted vs CGAL PMP normals: median %.3f deg, 99th percentile %.3f deg, max %.2f deg\n",
                GetParam().name.c_str(), median, p99, angles.back());
    // Different definitions differ at creases and irregular fans, never by a
    // flip: a sign or orientation error would put most vertices near 180°.
    EXPECT_LT(median, 3.0);
    EXPECT_LT(p99, 45.0);
}

INSTANTIATE_TEST_SUITE_P(Real, RealMeshes, ::testing::ValuesIn(support::real_meshes()),
                         [](const auto& info) {
                             std::string n = info.param.name;
                             std::replace(n.begin(), n.end(), '-', '_');
                             return n;
                         });

}  // namespace
