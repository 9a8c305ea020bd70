// The README's C++ quick start, verbatim: built and run by ctest (on a copy
// of the template named scan.ply) so that the README stays true.
#include <pcl/point_cloud.h>   // include PCL, OpenCV or Eigen first to enable their adapters
#include <pcl/point_types.h>
#include <morphface.hpp>
#include <cstdio>

int main() try {
    morphface::check_abi();                                  // header and library agree
    morphface::Mesh scan = morphface::Mesh::load("scan.ply");   // PLY, OBJ, OFF, STL, VRML
    mf_repair_report r = scan.repair();                      // non-manifold, duplicates, NaNs...
    std::printf("removed %zu unreferenced vertices\n", r.unreferenced_vertices_removed);
    auto loops = scan.boundary_loops();                      // ordered, along the faces
    morphface::Csr L = scan.laplacian(MF_LAPLACIAN_COTANGENT);
    pcl::PointCloud<pcl::PointXYZ> cloud;
    morphface::to_pcl(scan, cloud);                          // and back, read in place:
    morphface::Mesh same = morphface::from_pcl(cloud, morphface::to_pcl(scan).polygons);
    same.save("scan_repaired.ply");
    std::printf("%zu loops, %zu nonzeros\n", loops.size(), L.values.size());
} catch (const morphface::Error& e) {                        // status + message
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
}
