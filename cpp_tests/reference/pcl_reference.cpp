#include "pcl_reference.hpp"

#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_svd.h>

#include <cmath>

namespace {
pcl::PointCloud<pcl::PointXYZ>::Ptr cloud_of(const Vectors& pts) {
    auto c = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
    for (const auto& p : pts) c->push_back(pcl::PointXYZ(float(p[0]), float(p[1]), float(p[2])));
    return c;
}
}  // namespace

namespace pcl_ref {
struct KdTree::Impl {
    pcl::KdTreeFLANN<pcl::PointXYZ> tree;
};
KdTree::KdTree(const Vectors& points) : impl_(std::make_unique<Impl>()) { impl_->tree.setInputCloud(cloud_of(points)); }
KdTree::~KdTree() = default;
std::pair<std::uint32_t, double> KdTree::nearest(const std::array<double, 3>& q) const {
    std::vector<int> idx(1);
    std::vector<float> d2(1);
    impl_->tree.nearestKSearch(pcl::PointXYZ(float(q[0]), float(q[1]), float(q[2])), 1, idx, d2);
    return {static_cast<std::uint32_t>(idx[0]), std::sqrt(double(d2[0]))};
}

Eigen::Matrix4d estimate_rigid_svd(const Vectors& src, const Vectors& dst) {
    pcl::registration::TransformationEstimationSVD<pcl::PointXYZ, pcl::PointXYZ, double> svd;
    Eigen::Matrix4d t;
    svd.estimateRigidTransformation(*cloud_of(src), *cloud_of(dst), t);
    return t;
}

Eigen::Matrix4d icp(const Vectors& source, const Vectors& target, int max_iterations, bool* converged) {
    pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ, double> icp;
    icp.setInputSource(cloud_of(source));
    icp.setInputTarget(cloud_of(target));
    icp.setMaximumIterations(max_iterations);
    icp.setTransformationEpsilon(1e-14);
    icp.setEuclideanFitnessEpsilon(1e-14);
    pcl::PointCloud<pcl::PointXYZ> aligned;
    icp.align(aligned);
    if (converged) *converged = icp.hasConverged();
    return icp.getFinalTransformation();
}
}  // namespace pcl_ref
