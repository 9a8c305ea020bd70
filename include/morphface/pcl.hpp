/* morphface: PCL adapters for the C++ wrapper.
 *
 * Opt in with `#include <morphface/pcl.hpp>`, before or after
 * <morphface.hpp>: it includes <pcl/PolygonMesh.h> itself. (morphface.hpp also
 * includes this header when PCL was included before it, as it always did;
 * define MORPHFACE_NO_PCL to prevent that.)
 */
#ifndef MORPHFACE_PCL_HPP
#define MORPHFACE_PCL_HPP

#include <pcl/PolygonMesh.h>
#include <pcl/conversions.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include "../morphface.hpp"

namespace morphface {
/** A view of the xyz of a PCL cloud (PointXYZ, PointNormal, PointXYZRGB, ...) in place. */
template <typename PointT> mf_points_view points_view(const pcl::PointCloud<PointT>& cloud) {
    return mf_points_view{cloud.empty() ? nullptr : &cloud.points[0].x, cloud.size(), sizeof(PointT), sizeof(float), MF_SCALAR_FLOAT32};
}
/** A writable view of the xyz of a PCL cloud (its size must be the vertex count). */
template <typename PointT> mf_points_buffer points_buffer(pcl::PointCloud<PointT>& cloud) {
    return mf_points_buffer{cloud.empty() ? nullptr : &cloud.points[0].x, cloud.size(), sizeof(PointT), sizeof(float), MF_SCALAR_FLOAT32};
}
/** A mesh from a cloud and PCL polygons (polygons fan-triangulated), reading the cloud in place. */
template <typename PointT>
Mesh from_pcl(const pcl::PointCloud<PointT>& cloud, const std::vector<pcl::Vertices>& polygons) {
    std::vector<std::uint32_t> tris;
    for (const auto& p : polygons)
        for (std::size_t k = 1; k + 1 < p.vertices.size(); ++k) {
            tris.push_back(p.vertices[0]);
            tris.push_back(p.vertices[k]);
            tris.push_back(p.vertices[k + 1]);
        }
    return Mesh(points_view(cloud), indices_view(tris.empty() ? nullptr : tris.data(), tris.size() / 3));
}
/** A mesh from a point cloud alone (mf_mesh_from_cloud), read in place: an
 *  organised cloud (height > 1, NaN where a pixel has no depth) is
 *  triangulated on its grid facing cloud.sensor_origin_, dropping depth
 *  discontinuities; an unorganised one through its projection. Every point
 *  stays a vertex, in order (NaN and isolated ones unreferenced: repair()
 *  drops them). max_edge_ratio 0 is the default (4 point spacings). */
template <typename PointT> Mesh from_pcl_cloud(const pcl::PointCloud<PointT>& cloud, double max_edge_ratio = 0.0) {
    const bool organised = cloud.height > 1;
    const double eye[3] = {cloud.sensor_origin_[0], cloud.sensor_origin_[1], cloud.sensor_origin_[2]};
    const mf_points_view no_normals{nullptr, 0, 0, 0, MF_SCALAR_FLOAT32};
    mf_mesh* h = nullptr;
    check(mf_mesh_from_cloud(points_view(cloud), no_normals, organised ? cloud.width : 0, organised ? cloud.height : 0,
                             eye, max_edge_ratio, &h));
    return Mesh(h);
}
/** A mesh from a pcl::PolygonMesh (its cloud must have x, y, z fields). */
inline Mesh from_pcl(const pcl::PolygonMesh& pm) {
    pcl::PointCloud<pcl::PointXYZ> cloud;
    pcl::fromPCLPointCloud2(pm.cloud, cloud);
    return from_pcl(cloud, pm.polygons);
}
/** The vertices as a PCL cloud. */
inline void to_pcl(const Mesh& mesh, pcl::PointCloud<pcl::PointXYZ>& cloud) {
    cloud.resize(mesh.vertex_count());
    mesh.get_vertices(points_buffer(cloud));
}
/** The mesh as a pcl::PolygonMesh (PointXYZ cloud, triangles). */
inline pcl::PolygonMesh to_pcl(const Mesh& mesh) {
    pcl::PointCloud<pcl::PointXYZ> cloud;
    to_pcl(mesh, cloud);
    pcl::PolygonMesh pm;
    pcl::toPCLPointCloud2(cloud, pm.cloud);
    for (const auto& t : mesh.triangles()) {
        pcl::Vertices v;
        v.vertices.assign(t.begin(), t.end());
        pm.polygons.push_back(v);
    }
    return pm;
}
}  // namespace morphface

#endif /* MORPHFACE_PCL_HPP */
