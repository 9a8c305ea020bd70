// The C++ wrapper's adapters with real PCL, OpenCV and Eigen objects. The
// library headers come first so that morphface.hpp enables the adapters.
#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <opencv2/core.hpp>
#include <pcl/PolygonMesh.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "test_support.hpp"

#include <gtest/gtest.h>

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
