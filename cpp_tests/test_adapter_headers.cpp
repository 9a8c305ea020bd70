// The opt-in adapter headers, included after the library's own header: the
// include order that used to leave the adapters out.
#include <morphface.hpp>
#include <morphface/eigen.hpp>
#include <morphface/opencv.hpp>
#include <morphface/pcl.hpp>

#include <gtest/gtest.h>

namespace {

TEST(AdapterHeaders, WorkAfterTheLibraryHeader) {
    // Eigen: an N x 3 matrix as a view, and the Laplacian as a sparse matrix.
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> p;
    p << 0, 0, 0, 1, 0, 0, 0, 1, 0;
    const mf_points_view ev = morphface::points_view(p);
    EXPECT_EQ(ev.count, 3u);
    EXPECT_EQ(ev.point_stride, 24u);
    const std::vector<std::array<std::uint32_t, 3>> tri = {{0, 1, 2}};
    morphface::Mesh m(ev, morphface::indices_view(tri));
    const auto l = morphface::to_eigen(m.laplacian(MF_LAPLACIAN_UNIFORM));
    EXPECT_EQ(l.rows(), 3);
    EXPECT_DOUBLE_EQ(l.coeff(0, 0), -2.0);
    // OpenCV: a CV_64FC3 column.
    cv::Mat c(3, 1, CV_64FC3, p.data());
    EXPECT_EQ(morphface::points_view(c).count, 3u);
    // PCL: a cloud read in place.
    pcl::PointCloud<pcl::PointXYZ> cloud;
    morphface::to_pcl(m, cloud);
    EXPECT_EQ(morphface::points_view(cloud).data, static_cast<const void*>(&cloud.points[0].x));
}

}  // namespace
