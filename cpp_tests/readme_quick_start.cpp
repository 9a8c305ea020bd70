// The README's C++ quick start, verbatim: built and run by ctest (on a copy
// of the template named scan.ply) so that the README stays true.
#include <morphface.hpp>
#include <morphface/pcl.hpp>   // opt-in adapters: morphface/eigen.hpp, opencv.hpp, pcl.hpp
#include <cstdio>

int main() try {
    morphface::check_abi();                                  // header and library agree
    morphface::Mesh scan = morphface::Mesh::load("scan.ply");   // PLY, OBJ, OFF, STL, VRML; any unit and pose
    mf_repair_report r = scan.repair();                      // non-manifold, duplicates, NaNs...
    std::printf("removed %zu unreferenced vertices\n", r.unreferenced_vertices_removed);
    // Registration without landmarks: the face, its unit, pose and landmarks
    // are found in the scan; the built-in ICT template and prior do the rest.
    auto templ = morphface::Template::default_ict();
    morphface::Registration reg = morphface::register_scan(templ, scan, {});
    reg.mesh().save("registered.ply");                       // template topology, the scan's frame
    std::printf("point-to-surface %.2f %% IOD\n", reg.metrics().point_to_surface_percent_iod);
    morphface::Csr L = scan.laplacian(MF_LAPLACIAN_COTANGENT);
    pcl::PointCloud<pcl::PointXYZ> cloud;
    morphface::to_pcl(scan, cloud);                          // and back, read in place:
    morphface::Mesh same = morphface::from_pcl(cloud, morphface::to_pcl(scan).polygons);
    same.save("scan_repaired.ply");
    std::printf("%zu nonzeros\n", L.values.size());
} catch (const morphface::Error& e) {                        // status + message
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
}
