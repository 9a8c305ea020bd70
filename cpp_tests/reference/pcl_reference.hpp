// Reference computations through PCL 1.13: kd-tree nearest neighbours,
// SVD rigid estimation and ICP. Points are PCL's single precision.
#pragma once
#include "plain_mesh.hpp"

#include <Eigen/Core>
#include <memory>

namespace pcl_ref {
// KdTreeFLANN over the points (as float); nearestKSearch with k = 1.
class KdTree {
public:
    explicit KdTree(const Vectors& points);
    ~KdTree();
    std::pair<std::uint32_t, double> nearest(const std::array<double, 3>& q) const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};
// pcl::registration::TransformationEstimationSVD<PointXYZ, PointXYZ, double>.
Eigen::Matrix4d estimate_rigid_svd(const Vectors& src, const Vectors& dst);
// pcl::IterativeClosestPoint of `source` onto `target` points; returns the final transform.
Eigen::Matrix4d icp(const Vectors& source, const Vectors& target, int max_iterations, bool* converged);
}  // namespace pcl_ref
