// The C++ wrapper's adapters with real PCL, OpenCV and Eigen objects. The
// library headers come first so that morphface.hpp enables the adapters.
#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <opencv2/core.hpp>
#include <pcl/PolygonMesh.h>
#include <pcl/point_cloud.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include "test_support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>

namespace {

const std::string kTemplate = std::string(MORPHFACE_SOURCE_DIR) + "/data/template/ict_neutral.ply";

TEST(Adapters, PclCloudIsReadInPlace) {
    const auto ref = morphface::Mesh::load(kTemplate);
    pcl::PointCloud<pcl::PointXYZ> cloud;
    morphface::to_pcl(ref, cloud);
    ASSERT_EQ(cloud.size(), ref.vertex_count());
    // The view points into the cloud's own storage with PointXYZ's 16-byte stride.
    const mf_points_view view = morphface::points_view(cloud);
    EXPECT_EQ(view.data, static_cast<const void*>(&cloud.points[0].x));
    EXPECT_EQ(view.point_stride, sizeof(pcl::PointXYZ));
    EXPECT_EQ(view.point_stride, 16u);
    std::vector<pcl::Vertices> polygons;
    for (const auto& t : ref.triangles()) {
        pcl::Vertices v;
        v.vertices.assign(t.begin(), t.end());
        polygons.push_back(v);
    }
    const auto mesh = morphface::from_pcl(cloud, polygons);
    EXPECT_EQ(mesh.triangles(), ref.triangles());
    const auto a = mesh.vertices(), b = ref.vertices();
    for (std::size_t i = 0; i < a.size(); ++i)
        for (int c = 0; c < 3; ++c) ASSERT_EQ(a[i][c], static_cast<double>(static_cast<float>(b[i][c])));
    // A point type with more fields: PointNormal has a 48-byte stride.
    pcl::PointCloud<pcl::PointNormal> rich;
    for (const auto& p : cloud) {
        pcl::PointNormal q;
        q.x = p.x, q.y = p.y, q.z = p.z;
        rich.push_back(q);
    }
    EXPECT_EQ(morphface::from_pcl(rich, polygons).vertices(), mesh.vertices());
}

TEST(Adapters, PclPolygonMeshRoundTrip) {
    const auto ref = morphface::Mesh::load(kTemplate);
    const pcl::PolygonMesh pm = morphface::to_pcl(ref);
    EXPECT_EQ(pm.polygons.size(), ref.triangle_count());
    EXPECT_EQ(pm.cloud.width * pm.cloud.height, ref.vertex_count());
    const auto back = morphface::from_pcl(pm);
    EXPECT_EQ(back.triangles(), ref.triangles());
    // Quads are fan-triangulated.
    pcl::PointCloud<pcl::PointXYZ> c;
    c.push_back({0, 0, 0}), c.push_back({1, 0, 0}), c.push_back({1, 1, 0}), c.push_back({0, 1, 0});
    pcl::Vertices quad;
    quad.vertices = {0, 1, 2, 3};
    EXPECT_EQ(morphface::from_pcl(c, {quad}).triangle_count(), 2u);
}

TEST(Adapters, PclCloudsWithoutPolygonsAreTriangulated) {
    // Unorganised: the template's vertices alone (dense on the face, sparse
    // on the scalp). Nearly all come back in triangles covering its surface.
    auto ref = morphface::Mesh::load(kTemplate);
    pcl::PointCloud<pcl::PointXYZ> cloud;
    morphface::to_pcl(ref, cloud);
    const auto mesh = morphface::from_pcl_cloud(cloud);
    ASSERT_EQ(mesh.vertex_count(), ref.vertex_count());
    std::vector<bool> used(mesh.vertex_count(), false);
    for (const auto& t : mesh.triangles())
        for (auto v : t) used[v] = true;
    const auto n_used = std::count(used.begin(), used.end(), true);
    const auto sum = [](const std::vector<double>& a) { return std::accumulate(a.begin(), a.end(), 0.0); };
    const double area = sum(mesh.face_areas()), ref_area = sum(ref.face_areas());
    std::printf("  unorganised PointXYZ cloud of the template: %ld of %zu points in %zu triangles, area %.3f of the mesh's\n",
                static_cast<long>(n_used), used.size(), mesh.triangle_count(), area / ref_area);
    EXPECT_GT(n_used, 0.97 * used.size());
    // Above 1: without faces nothing says the eye and mouth openings are holes.
    EXPECT_GT(area, 0.95 * ref_area);
    EXPECT_LT(area, 1.1 * ref_area);

    // Organised: a 64 x 48 depth image of a ball before a wall, NaN outside
    // a disc. No triangle joins the ball to the wall; all face the sensor.
    pcl::PointCloud<pcl::PointXYZ> image(64, 48);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (std::uint32_t r = 0; r < image.height; ++r)
        for (std::uint32_t c = 0; c < image.width; ++c) {
            const float x = 2.0f * c / (image.width - 1) - 1.0f, y = 2.0f * r / (image.height - 1) - 1.0f;
            const float rr = x * x + y * y;
            const float z = rr < 0.36f ? 5.0f - std::sqrt(0.36f - rr) : 8.0f;
            image.at(c, r) = rr > 1.0f ? pcl::PointXYZ(nan, nan, nan) : pcl::PointXYZ(x * z / 4, y * z / 4, z);
        }
    ASSERT_TRUE(image.isOrganized());
    const auto grid = morphface::from_pcl_cloud(image);
    const auto v = grid.vertices();
    std::size_t mixed = 0, away = 0;
    for (const auto& t : grid.triangles()) {
        int on_wall = 0;
        for (auto i : t) on_wall += v[i][2] == 8.0;
        mixed += on_wall != 0 && on_wall != 3;
        const auto &a = v[t[0]], &b = v[t[1]], &c = v[t[2]];
        const double n[3] = {(b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1]),
                             (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2]),
                             (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])};
        away += n[0] * a[0] + n[1] * a[1] + n[2] * a[2] > 0;  // the sensor is at the origin
    }
    EXPECT_GT(grid.triangle_count(), 3000u);
    EXPECT_EQ(mixed, 0u) << "triangles across the depth step";
    EXPECT_EQ(away, 0u) << "triangles facing away from the sensor";
    // The same cloud written by PCL (binary and ASCII PCD) and read back by
    // the library gives the same triangles.
    for (const bool binary : {true, false}) {
        const auto path = std::string(::testing::TempDir()) + (binary ? "image_binary.pcd" : "image_ascii.pcd");
        ASSERT_EQ(binary ? pcl::io::savePCDFileBinary(path, image) : pcl::io::savePCDFileASCII(path, image), 0);
        const auto read = morphface::Mesh::load_scan(path);
        EXPECT_EQ(read.vertex_count(), grid.vertex_count());
        if (binary)
            EXPECT_EQ(read.triangles(), grid.triangles());
        else  // PCL's ASCII keeps 8 digits, so near-ties of a cell's diagonals may split the other way
            EXPECT_NEAR(static_cast<double>(read.triangle_count()), static_cast<double>(grid.triangle_count()),
                        0.005 * grid.triangle_count());
        std::remove(path.c_str());
    }
    // A grid that does not match the count is refused with a message.
    mf_mesh* h = nullptr;
    const mf_points_view none{nullptr, 0, 0, 0, MF_SCALAR_FLOAT32};
    EXPECT_EQ(mf_mesh_from_cloud(morphface::points_view(image), none, 10, 10, nullptr, 0.0, &h),
              MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()).find("10 x 10"), std::string::npos);
    EXPECT_EQ(mf_mesh_from_cloud(morphface::points_view(image), none, 0, 0, nullptr, 0.5, &h), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(h, nullptr);

    // mf_scan_load's bad input: a status and a message naming the problem, no handle.
    const auto dir = std::string(::testing::TempDir());
    EXPECT_EQ(mf_scan_load(nullptr, 0.0, &h), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_scan_load((dir + "no_such_scan.pcd").c_str(), 0.0, &h), MF_ERROR_IO);
    EXPECT_NE(std::string(mf_last_error_message()).find("no_such_scan.pcd"), std::string::npos);
    const auto bad = dir + "bad_header.pcd";
    {
        std::FILE* f = std::fopen(bad.c_str(), "w");
        ASSERT_NE(f, nullptr);
        std::fputs("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\n"
                   "HEIGHT 1\nPOINTS 7\nDATA ascii\n0 0 0\n1 0 0\n0 1 0\n", f);
        std::fclose(f);
    }
    EXPECT_EQ(mf_scan_load(bad.c_str(), 0.0, &h), MF_ERROR_PARSE);
    EXPECT_NE(std::string(mf_last_error_message()).find("bad_header.pcd"), std::string::npos);
    std::remove(bad.c_str());
    const auto good = dir + "image_for_ratio.pcd";
    ASSERT_EQ(pcl::io::savePCDFileBinary(good, image), 0);
    EXPECT_EQ(mf_scan_load(good.c_str(), 0.5, &h), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()).find("max_edge_ratio"), std::string::npos);
    EXPECT_EQ(mf_scan_load(good.c_str(), 0.0, nullptr), MF_ERROR_NULL_ARGUMENT);
    std::remove(good.c_str());
    EXPECT_EQ(h, nullptr);
}

TEST(Adapters, OpenCvMatricesIncludingPaddedRows) {
    const auto ref = morphface::Mesh::load(kTemplate);
    const cv::Mat v64 = morphface::to_cv_vertices(ref);  // N x 1 CV_64FC3
    ASSERT_EQ(v64.type(), CV_64FC3);
    cv::Mat f(static_cast<int>(ref.triangle_count()), 3, CV_32S);
    const auto tris = ref.triangles();
    for (int i = 0; i < f.rows; ++i)
        for (int k = 0; k < 3; ++k) f.at<int>(i, k) = static_cast<int>(tris[i][k]);
    EXPECT_EQ(morphface::from_cv(v64, f).vertices(), ref.vertices());
    cv::Mat v32;
    v64.convertTo(v32, CV_32FC3);
    const auto m32 = morphface::from_cv(v32, f);
    EXPECT_NEAR(m32.vertices()[100][1], ref.vertices()[100][1], 1e-5);
    // N x 3 single channel, as a column block of a wider matrix: padded rows.
    cv::Mat wide(v64.rows, 5, CV_64F, cv::Scalar(-7));
    v64.reshape(1).copyTo(wide(cv::Rect(1, 0, 3, v64.rows)));
    const cv::Mat block = wide(cv::Rect(1, 0, 3, v64.rows));
    EXPECT_FALSE(block.isContinuous());
    EXPECT_EQ(morphface::from_cv(block, f).vertices(), ref.vertices());
    EXPECT_THROW(morphface::points_view(cv::Mat(4, 4, CV_64F)), morphface::Error);
    EXPECT_THROW(morphface::points_view(cv::Mat(4, 1, CV_8UC3)), morphface::Error);
}

TEST(Adapters, EigenRowAndColumnMajor) {
    const auto ref = morphface::Mesh::load(kTemplate);
    const morphface::VerticesXd V = morphface::to_eigen_vertices(ref);  // row-major
    const morphface::TrianglesXi F = morphface::to_eigen_triangles(ref);
    EXPECT_EQ(morphface::from_eigen(V, F).vertices(), ref.vertices());
    const Eigen::MatrixXd Vc = V;  // column-major: coordinate stride N doubles
    const mf_points_view cv = morphface::points_view(Vc);
    EXPECT_EQ(cv.point_stride, sizeof(double));
    EXPECT_EQ(cv.coord_stride, sizeof(double) * static_cast<std::size_t>(V.rows()));
    EXPECT_EQ(morphface::from_eigen(Vc, F).vertices(), ref.vertices());
    const Eigen::MatrixXf Vf = V.cast<float>();
    EXPECT_NEAR(morphface::from_eigen(Vf, F).vertices()[5][2], V(5, 2), 1e-5);
    // A 3-column block of a wider column-major matrix.
    Eigen::MatrixXd wide = Eigen::MatrixXd::Constant(V.rows(), 5, -1.0);
    wide.middleCols(1, 3) = V;
    EXPECT_EQ(morphface::from_eigen(wide.middleCols(1, 3), F).vertices(), ref.vertices());
    EXPECT_THROW(morphface::points_view(Eigen::MatrixXd(4, 2)), morphface::Error);
    // Writing back into an Eigen matrix in place.
    Eigen::MatrixXd out(V.rows(), 3);
    ref.get_vertices(morphface::points_buffer(out));
    EXPECT_TRUE(out.isApprox(V, 0.0));
}

TEST(Adapters, LaplacianAsEigenSparse) {
    const auto ref = morphface::Mesh::load(kTemplate);
    const auto L = morphface::to_eigen(ref.laplacian(MF_LAPLACIAN_COTANGENT));
    const Eigen::VectorXd ones = Eigen::VectorXd::Ones(L.cols());
    EXPECT_LT((L * ones).cwiseAbs().maxCoeff(), 1e-12);
    const Eigen::SparseMatrix<double> Lt = L.transpose();
    EXPECT_LT((Eigen::SparseMatrix<double>(L) - Lt).norm(), 1e-12);
    // Negative semi-definite: xᵀ L x ≤ 0 for the coordinates.
    const morphface::VerticesXd V = morphface::to_eigen_vertices(ref);
    for (int c = 0; c < 3; ++c) {
        const Eigen::VectorXd x = V.col(c);
        EXPECT_LE(x.dot(L * x), 0.0);
    }
}

}  // namespace
