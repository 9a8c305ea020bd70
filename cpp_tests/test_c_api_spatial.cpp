// Bad input to the spatial and alignment entry points of the C API.
#include <morphface.h>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace {

const double kPts[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0.2};
const std::uint32_t kTris[] = {0, 1, 2, 0, 2, 3};
mf_points_view pts(const double* p = kPts, std::size_t n = 4) { return mf_points_view{p, n, 24, 8, MF_SCALAR_FLOAT64}; }
std::string last() { return mf_last_error_message(); }

struct Fixture : ::testing::Test {
    mf_mesh* mesh = nullptr;
    mf_surface_index* index = nullptr;
    void SetUp() override {
        ASSERT_EQ(mf_mesh_create(pts(), mf_indices_view{kTris, 2, 12, 4, MF_INDEX_UINT32}, &mesh), MF_OK);
        ASSERT_EQ(mf_surface_index_create(mesh, &index), MF_OK);
    }
    void TearDown() override {
        mf_surface_index_destroy(index);
        mf_mesh_destroy(mesh);
    }
};

TEST_F(Fixture, SurfaceIndexArguments) {
    mf_surface_index* other = nullptr;
    EXPECT_EQ(mf_surface_index_create(nullptr, &other), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_surface_index_create(mesh, nullptr), MF_ERROR_NULL_ARGUMENT);
    mf_surface_index_destroy(nullptr);
    double d[2];
    mf_closest_points_out out{};
    out.distances = d;
    EXPECT_EQ(mf_surface_index_closest_points(index, pts(kPts, 2), INFINITY, &out), MF_ERROR_INVALID_ARGUMENT)
        << "struct_size unset";
    out.struct_size = sizeof out;
    EXPECT_EQ(mf_surface_index_closest_points(nullptr, pts(kPts, 2), INFINITY, &out), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_surface_index_closest_points(index, pts(kPts, 2), INFINITY, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_surface_index_closest_points(index, pts(kPts, 2), 0.0, &out), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_surface_index_closest_points(index, pts(kPts, 2), std::nan(""), &out), MF_ERROR_INVALID_ARGUMENT);
    auto bad = pts(kPts, 2);
    bad.point_stride = 0;
    EXPECT_EQ(mf_surface_index_closest_points(index, bad, INFINITY, &out), MF_ERROR_INVALID_ARGUMENT);
    double buf[3];
    out.points = mf_points_buffer{buf, 1, 24, 8, MF_SCALAR_FLOAT64};  // one slot for two queries
    EXPECT_EQ(mf_surface_index_closest_points(index, pts(kPts, 2), INFINITY, &out), MF_ERROR_BUFFER_TOO_SMALL);
    // A NaN query and a far one with a limit: no closest point, not an error.
    const double q[] = {NAN, 0, 0, 0.5, 0.5, 100};
    std::uint32_t tri[2];
    mf_feature feat[2];
    out.points = mf_points_buffer{nullptr, 0, 24, 8, MF_SCALAR_FLOAT64};
    out.triangles = tri;
    out.features = feat;
    ASSERT_EQ(mf_surface_index_closest_points(index, pts(q, 2), 10.0, &out), MF_OK) << last();
    EXPECT_EQ(feat[0], MF_FEATURE_NONE);
    EXPECT_EQ(feat[1], MF_FEATURE_NONE);
    EXPECT_EQ(tri[0], UINT32_MAX);
    EXPECT_TRUE(std::isinf(d[1]));
    ASSERT_EQ(mf_surface_index_closest_points(index, pts(q + 3, 1), INFINITY, &out), MF_OK);
    EXPECT_NE(feat[0], MF_FEATURE_NONE) << "found without a limit";
    EXPECT_TRUE(d[0] > 99.7 && d[0] < 100.0) << d[0];
}

TEST(CApiSpatial, PointIndexArguments) {
    mf_point_index* index = nullptr;
    EXPECT_EQ(mf_point_index_create(pts(kPts, 0), &index), MF_ERROR_INVALID_MESH) << "no points";
    const double nan_pts[] = {0, 0, NAN};
    EXPECT_EQ(mf_point_index_create(pts(nan_pts, 1), &index), MF_ERROR_INVALID_MESH);
    ASSERT_EQ(mf_point_index_create(pts(), &index), MF_OK);
    std::uint32_t idx[8];
    double dist[8];
    EXPECT_EQ(mf_point_index_nearest(index, pts(kPts, 1), 0, idx, dist), MF_ERROR_INVALID_ARGUMENT);
    ASSERT_EQ(mf_point_index_nearest(index, pts(kPts, 1), 6, idx, dist), MF_OK);
    EXPECT_EQ(idx[0], 0u);
    EXPECT_EQ(idx[4], UINT32_MAX) << "only 4 points";
    EXPECT_TRUE(std::isinf(dist[5]));
    double normals[12];
    EXPECT_EQ(mf_point_index_normals(index, 2, nullptr, mf_points_buffer{normals, 4, 24, 8, MF_SCALAR_FLOAT64}),
              MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_point_index_normals(index, 3, nullptr, mf_points_buffer{normals, 3, 24, 8, MF_SCALAR_FLOAT64}),
              MF_ERROR_BUFFER_TOO_SMALL);
    const double eye[] = {0, 0, 10};
    ASSERT_EQ(mf_point_index_normals(index, 4, eye, mf_points_buffer{normals, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    EXPECT_GT(normals[2], 0.9);
    mf_point_index_destroy(index);
    mf_point_index_destroy(nullptr);
}

TEST(CApiSpatial, SimilarityArguments) {
    mf_similarity t;
    const double line[] = {0, 0, 0, 1, 1, 1, 2, 2, 2};
    EXPECT_EQ(mf_similarity_from_points(pts(line, 3), pts(line, 3), nullptr, 1, &t), MF_ERROR_DEGENERATE);
    EXPECT_NE(last().find("collinear"), std::string::npos) << last();
    EXPECT_EQ(mf_landmarks_check(pts(line, 3)), MF_ERROR_DEGENERATE);
    EXPECT_EQ(mf_landmarks_check(pts(kPts, 2)), MF_ERROR_DEGENERATE);
    EXPECT_NE(last().find("at least 3"), std::string::npos) << last();
    EXPECT_EQ(mf_landmarks_check(pts()), MF_OK);
    EXPECT_EQ(mf_similarity_from_points(pts(), pts(kPts, 3), nullptr, 1, &t), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_similarity_from_points(pts(), pts(), nullptr, 1, nullptr), MF_ERROR_NULL_ARGUMENT);
    const double zero_w[] = {0, 0, 1, 1};
    EXPECT_EQ(mf_similarity_from_points(pts(), pts(), zero_w, 1, &t), MF_ERROR_DEGENERATE) << "2 usable pairs";
    ASSERT_EQ(mf_similarity_from_points(pts(), pts(), nullptr, 1, &t), MF_OK);
    EXPECT_NEAR(t.scale, 1.0, 1e-12);
    EXPECT_NEAR(t.rotation[0], 1.0, 1e-12);
    std::uint8_t flags[4];
    mf_robust_alignment_report r{};
    EXPECT_EQ(mf_similarity_from_landmarks_robust(pts(), pts(), 1, &t, flags, &r), MF_ERROR_INVALID_ARGUMENT);
    r.struct_size = sizeof r;
    ASSERT_EQ(mf_similarity_from_landmarks_robust(pts(), pts(), 1, &t, flags, &r), MF_OK) << last();
    EXPECT_EQ(r.inliers, 4u);
    mf_similarity bad = t;
    bad.rotation[0] = 2;  // not a rotation
    double out[12];
    EXPECT_EQ(mf_similarity_apply(&bad, pts(), mf_points_buffer{out, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_ERROR_INVALID_ARGUMENT);
    bad = t;
    bad.scale = -1;
    EXPECT_EQ(mf_similarity_apply(&bad, pts(), mf_points_buffer{out, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_ERROR_INVALID_ARGUMENT);
    ASSERT_EQ(mf_similarity_apply(&t, pts(), mf_points_buffer{out, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    EXPECT_NEAR(out[11], 0.2, 1e-12);
}

TEST_F(Fixture, IcpAndCorrespondenceArguments) {
    mf_similarity t;
    mf_icp_options o;
    ASSERT_EQ(mf_icp_options_init(&o, sizeof o), MF_OK);
    mf_icp_options bad = o;
    bad.metric = 9;
    EXPECT_EQ(mf_icp(pts(), index, &bad, nullptr, &t, nullptr), MF_ERROR_INVALID_ARGUMENT);
    bad = o;
    bad.with_scale = 1;  // point-to-plane cannot
    EXPECT_EQ(mf_icp(pts(), index, &bad, nullptr, &t, nullptr), MF_ERROR_INVALID_ARGUMENT);
    bad = o;
    bad.trim_fraction = 1.5;
    EXPECT_EQ(mf_icp(pts(), index, &bad, nullptr, &t, nullptr), MF_ERROR_INVALID_ARGUMENT);
    bad = o;
    bad.struct_size = 0;
    EXPECT_EQ(mf_icp(pts(), index, &bad, nullptr, &t, nullptr), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_icp(pts(), nullptr, &o, nullptr, &t, nullptr), MF_ERROR_NULL_ARGUMENT);
    mf_icp_report r{};
    EXPECT_EQ(mf_icp(pts(), index, &o, nullptr, &t, &r), MF_ERROR_INVALID_ARGUMENT) << "report size unset";
    r.struct_size = sizeof r;
    o.metric = MF_ICP_POINT_TO_POINT;
    ASSERT_EQ(mf_icp(pts(), index, &o, nullptr, &t, &r), MF_OK) << last();
    EXPECT_TRUE(r.converged);
    EXPECT_LT(r.rms, 1e-12);

    mf_correspondence_rules rules;
    ASSERT_EQ(mf_correspondence_rules_init(&rules, sizeof rules), MF_OK);
    mf_correspondence_rules wrong = rules;
    wrong.distance_limit_kind = 7;
    double w[4];
    std::int32_t st[4];
    EXPECT_EQ(mf_find_correspondences(mesh, index, &wrong, mf_points_buffer{}, w, st, nullptr), MF_ERROR_INVALID_ARGUMENT);
    wrong = rules;
    wrong.robust_kind = MF_ROBUST_WELSCH;
    wrong.robust_scale = 0;
    EXPECT_EQ(mf_find_correspondences(mesh, index, &wrong, mf_points_buffer{}, w, st, nullptr), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_find_correspondences(nullptr, index, &rules, mf_points_buffer{}, w, st, nullptr), MF_ERROR_NULL_ARGUMENT);
    mf_correspondence_report rep{};
    rep.struct_size = sizeof rep;
    rules.reject_boundary = 0;
    ASSERT_EQ(mf_find_correspondences(mesh, index, &rules, mf_points_buffer{}, w, st, &rep), MF_OK) << last();
    EXPECT_EQ(rep.accepted, 4u);
    EXPECT_EQ(st[2], MF_CORRESPONDENCE_ACCEPTED);
    rules.reject_boundary = 1;  // every vertex of this patch is on its boundary
    ASSERT_EQ(mf_find_correspondences(mesh, index, &rules, mf_points_buffer{}, w, st, &rep), MF_OK);
    EXPECT_EQ(rep.boundary, 4u);
    EXPECT_EQ(w[0], 0.0);

    const std::uint32_t tri[] = {1, 5};
    const double bary[] = {0.2, 0.3, 0.5, 1, 0, 0};
    double p[6];
    EXPECT_EQ(mf_mesh_evaluate_barycentric(mesh, tri, bary, 2, mf_points_buffer{p, 2, 24, 8, MF_SCALAR_FLOAT64}),
              MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(last().find("triangle 5"), std::string::npos) << last();
    ASSERT_EQ(mf_mesh_evaluate_barycentric(mesh, tri, bary, 1, mf_points_buffer{p, 1, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    EXPECT_NEAR(p[0], 0.2 * 0 + 0.3 * 1 + 0.5 * 0, 1e-15);  // triangle (0, 2, 3)
    EXPECT_NEAR(p[1], 0.3 * 1 + 0.5 * 1, 1e-15);
}

}  // namespace
