// Closest points, nearest vertices, similarity estimation and ICP on the
// real scans, against CGAL's AABB tree, PCL's kd-tree, PCL's SVD estimator,
// Eigen::umeyama and PCL's ICP.
#include <Eigen/Geometry>

#include "reference/cgal_reference.hpp"
#include "reference/pcl_reference.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <fstream>

namespace {

const std::string kTemplate = std::string(MORPHFACE_SOURCE_DIR) + "/data/template/ict_neutral.ply";

std::vector<std::uint32_t> template_landmarks() {
    std::ifstream in(std::string(MORPHFACE_SOURCE_DIR) + "/data/template/ict_neutral_landmarks.txt");
    std::vector<std::uint32_t> v;
    for (std::uint32_t i; in >> i;) v.push_back(i);
    return v;
}

// The template's vertices, raw (centimetres) and, for scans with landmarks,
// moved onto the scan by a similarity from the landmarks: queries near and far.
std::vector<std::vector<morphface::Point>> query_sets(const std::string& scan_name) {
    const auto tv = morphface::Mesh::load(kTemplate).vertices();
    std::vector<std::vector<morphface::Point>> sets{tv};
    std::string lm;
    std::size_t first = 0;
    if (scan_name == "james") lm = support::bundled_data_dir() + "/scans/james/james_landmarks_ibug68.txt";
    if (scan_name == "flame-demo") lm = support::bundled_data_dir() + "/scans/flame-demo/scan_landmarks_ibug51.txt", first = 17;
    if (lm.empty()) return sets;
    const auto scan_lm = morphface::load_landmarks(lm);
    const auto idx = template_landmarks();
    std::vector<morphface::Point> src, dst;
    for (std::size_t i = 0; i < scan_lm.size(); ++i) {
        src.push_back(tv[idx[first + i]]);
        dst.push_back(scan_lm[i]);
    }
    const mf_similarity t = morphface::similarity_from_landmarks(src, dst, true);
    std::vector<morphface::Point> moved;
    for (const auto& p : tv) moved.push_back(morphface::apply(t, p));
    sets.push_back(moved);
    return sets;
}

class Scans : public ::testing::TestWithParam<support::RealMesh> {};

TEST_P(Scans, ClosestPointsMatchCgalAabbTree) {
    const auto scan = morphface::Mesh::load(GetParam().path);  // as read: CGAL's tree takes any soup
    const PlainMesh plain = support::to_plain(scan);
    const cgal_ref::AabbTree cgal(plain);
    const morphface::SurfaceIndex ours(scan);
    for (const auto& queries : query_sets(GetParam().name)) {
        const auto hits = ours.closest(queries);
        double worst = 0;
        std::size_t other_face = 0;
        for (std::size_t i = 0; i < queries.size(); ++i) {
            const auto ref = cgal.closest(queries[i]);
            ASSERT_EQ(hits[i].feature != MF_FEATURE_NONE, true);
            const double rel = std::abs(hits[i].distance - ref.distance) / std::max(ref.distance, 1e-300);
            worst = std::max(worst, rel);
            ASSERT_LE(rel, 1e-9) << GetParam().name << " query " << i;
            if (hits[i].triangle != ref.face) {
                // Equidistant faces (a vertex or edge shared by several): ours must be as close.
                ++other_face;
                const double d = cgal.distance_to_face(queries[i], hits[i].triangle);
                ASSERT_LE(std::abs(d - ref.distance), 1e-9 * std::max(ref.distance, 1e-300)) << "query " << i;
            }
            // The barycentric coordinates reproduce the point.
            const auto& t = plain.triangles[hits[i].triangle];
            for (int c = 0; c < 3; ++c) {
                double r = 0;
                for (int k = 0; k < 3; ++k) r += hits[i].barycentric[k] * plain.vertices[t[k]][c];
                ASSERT_NEAR(r, hits[i].point[c], 1e-9 * (1 + std::abs(r)));
            }
        }
        std::printf("  %-14s %zu queries: worst relative distance difference %.1e, %zu on another equidistant face\n",
                    GetParam().name.c_str(), queries.size(), worst, other_face);
    }
}

TEST_P(Scans, NearestVerticesMatchPclKdTree) {
    auto scan = morphface::Mesh::load(GetParam().path);
    // PCL stores floats: index the same float coordinates on both sides.
    Vectors pts;
    for (const auto& p : scan.vertices()) pts.push_back({double(float(p[0])), double(float(p[1])), double(float(p[2]))});
    const pcl_ref::KdTree pcl(pts);
    const morphface::PointIndex ours(pts);
    for (const auto& queries : query_sets(GetParam().name)) {
        std::vector<std::uint32_t> idx;
        std::vector<double> dist;
        ours.nearest(morphface::points_view(queries), 1, idx, dist);
        std::size_t ties = 0;
        for (std::size_t i = 0; i < queries.size(); ++i) {
            const auto [j, d] = pcl.nearest(queries[i]);
            ASSERT_NEAR(dist[i], d, 1e-5 * (1 + d)) << "query " << i;  // PCL computes in float
            if (idx[i] != j) {
                // Another vertex at the same distance (coincident vertices, float ties).
                ++ties;
                const double dj = std::sqrt(std::pow(pts[j][0] - queries[i][0], 2) + std::pow(pts[j][1] - queries[i][1], 2) +
                                            std::pow(pts[j][2] - queries[i][2], 2));
                ASSERT_NEAR(dj, dist[i], 1e-5 * (1 + dj)) << "query " << i;
            }
        }
        std::printf("  %-14s %zu queries: same nearest vertex, or an equidistant one (%zu)\n", GetParam().name.c_str(),
                    queries.size(), ties);
    }
}

INSTANTIATE_TEST_SUITE_P(Real, Scans, ::testing::ValuesIn(support::real_scans()),
                         [](const auto& info) {
                             std::string n = info.param.name;
                             std::replace(n.begin(), n.end(), '-', '_');
                             return n;
                         });

Eigen::Matrix4d matrix(const mf_similarity& t) {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) m(r, c) = t.scale * t.rotation[3 * r + c];
        m(r, 3) = t.translation[r];
    }
    return m;
}

TEST(Alignment, SimilarityMatchesPclSvdAndEigenUmeyama) {
    const auto james = morphface::Mesh::load(support::bundled_data_dir() + "/scans/james/james.obj");
    Vectors src;
    for (const auto& p : james.vertices()) src.push_back({double(float(p[0])), double(float(p[1])), double(float(p[2]))});
    const Eigen::Affine3d truth = Eigen::Translation3d(12.0, -30.0, 7.5) *
                                  Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.3, -1.0, 0.2).normalized()) *
                                  Eigen::Scaling(1.0);
    Vectors dst;
    for (const auto& p : src) {
        const Eigen::Vector3d q = truth * Eigen::Vector3d(p[0], p[1], p[2]);
        dst.push_back({double(float(q[0])), double(float(q[1])), double(float(q[2]))});
    }
    // Rigid, against PCL's SVD estimator (double precision, on the same float points).
    const Eigen::Matrix4d ours = matrix(morphface::similarity_from_points(morphface::points_view(src), morphface::points_view(dst), false));
    const Eigen::Matrix4d pcl = pcl_ref::estimate_rigid_svd(src, dst);
    // PCL accumulates its centroids from the float cloud: agreement to ~1e-10.
    EXPECT_LT((ours - pcl).block(0, 0, 3, 3).cwiseAbs().maxCoeff(), 1e-8) << ours << "\n" << pcl;
    EXPECT_LT((ours - pcl).col(3).cwiseAbs().maxCoeff(), 1e-6) << ours << "\n" << pcl;
    EXPECT_LT((ours - truth.matrix()).cwiseAbs().maxCoeff(), 1e-5) << "the float-rounded motion is recovered";
    // With scale (mm to m), against Eigen::umeyama.
    Eigen::Matrix3Xd S(3, src.size()), D(3, src.size());
    for (std::size_t i = 0; i < src.size(); ++i) {
        S.col(i) = Eigen::Vector3d(src[i][0], src[i][1], src[i][2]);
        D.col(i) = 0.001 * Eigen::Vector3d(dst[i][0], dst[i][1], dst[i][2]);
    }
    Vectors dst_m;
    for (std::size_t i = 0; i < src.size(); ++i) dst_m.push_back({D(0, i), D(1, i), D(2, i)});
    const mf_similarity scaled = morphface::similarity_from_points(morphface::points_view(src), morphface::points_view(dst_m), true);
    const Eigen::Matrix4d eig = Eigen::umeyama(S, D, true);
    EXPECT_LT((matrix(scaled) - eig).cwiseAbs().maxCoeff(), 1e-12) << matrix(scaled) << "\n" << eig;
    EXPECT_NEAR(scaled.scale, 0.001, 1e-9);
}

TEST(Alignment, IcpRecoversAKnownMotionOnARealScanLikePcl) {
    const auto scan = morphface::Mesh::load(support::bundled_data_dir() + "/scans/nricp/faceTarget.ply");
    const auto v = scan.vertices();
    const morphface::SurfaceIndex target(scan);
    // A small known motion: 4 degrees and 3 % of the face size.
    const auto [lo, hi] = scan.bounding_box();
    const double size = std::sqrt(std::pow(hi[0] - lo[0], 2) + std::pow(hi[1] - lo[1], 2) + std::pow(hi[2] - lo[2], 2));
    const Eigen::Affine3d truth = Eigen::Translation3d(0.02 * size, -0.01 * size, 0.015 * size) *
                                  Eigen::AngleAxisd(4.0 * M_PI / 180, Eigen::Vector3d(0.2, 1.0, -0.3).normalized());
    const Eigen::Affine3d inv = truth.inverse();
    Vectors moved;
    for (const auto& p : v) {
        const Eigen::Vector3d q = inv * Eigen::Vector3d(p[0], p[1], p[2]);
        moved.push_back({q[0], q[1], q[2]});
    }
    for (int metric : {MF_ICP_POINT_TO_PLANE, MF_ICP_POINT_TO_POINT}) {
        mf_icp_options o;
        ASSERT_EQ(mf_icp_options_init(&o, sizeof o), MF_OK);
        o.metric = metric;
        o.max_iterations = 2000;
        mf_icp_report r{};
        const Eigen::Matrix4d ours = matrix(morphface::icp(morphface::points_view(moved), target, &o, nullptr, &r));
        const double err = (ours - truth.matrix()).cwiseAbs().maxCoeff();
        std::printf("  morphface ICP (%s): %u iterations, max matrix error %.1e, rms %.1e\n",
                    metric == MF_ICP_POINT_TO_PLANE ? "point-to-plane" : "point-to-point", r.iterations, err, r.rms);
        EXPECT_TRUE(r.converged);
        EXPECT_LT((ours.topLeftCorner<3, 3>() - truth.matrix().topLeftCorner<3, 3>()).cwiseAbs().maxCoeff(), 1e-6);
        EXPECT_LT((ours.col(3) - truth.matrix().col(3)).cwiseAbs().maxCoeff(), 1e-6 * size);
    }
    bool converged = false;
    const Eigen::Matrix4d pcl = pcl_ref::icp(moved, v, 200, &converged);
    const double pcl_err = (pcl - truth.matrix()).cwiseAbs().maxCoeff();
    std::printf("  PCL IterativeClosestPoint (float): converged %d, max matrix error %.1e\n", converged, pcl_err);
    EXPECT_LT(pcl_err, 1e-2) << "PCL, the reference, recovers the same motion";
}

TEST(Alignment, TwoWrongLandmarksOfSixtyEightDoNotRuinThePose) {
    const auto lm = morphface::load_landmarks(support::bundled_data_dir() + "/scans/james/james_landmarks_ibug68.txt");
    ASSERT_EQ(lm.size(), 68u);
    const Eigen::Affine3d truth = Eigen::Translation3d(100, -50, 30) * Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized());
    std::vector<morphface::Point> dst;
    for (const auto& p : lm) {
        const Eigen::Vector3d q = truth * Eigen::Vector3d(p[0], p[1], p[2]);
        dst.push_back({q[0], q[1], q[2]});
    }
    dst[30][0] += 50.0;  // 5 cm off (mm)
    dst[8][2] -= 50.0;
    std::vector<std::uint8_t> inliers;
    const mf_similarity t = morphface::similarity_from_landmarks(lm, dst, true, &inliers);
    const Eigen::Matrix3d r = matrix(t).topLeftCorner<3, 3>() / t.scale;
    const double angle = Eigen::AngleAxisd(r * truth.rotation().transpose()).angle() * 180 / M_PI;
    std::printf("  robust landmark alignment: rotation error %.2e deg, scale %.9f\n", angle, t.scale);
    EXPECT_LT(angle, 1.0);
    EXPECT_EQ(inliers[30], 0);
    EXPECT_EQ(inliers[8], 0);
}

}  // namespace
