// Loads a face mesh into Eigen, smooths it with implicit Laplacian steps
// (M - λL) x' = M x solved by Eigen, and writes the result back through
// morphface. Shows the Eigen adapters and the Laplacian/mass conventions.
//
//   smooth_face in.ply out.ply [lambda]
#include <Eigen/Core>
#include <Eigen/SparseCholesky>

#include <morphface.hpp>

#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) try {
    if (argc < 3) {
        std::fprintf(stderr, "usage: %s IN OUT [lambda]\n", argv[0]);
        return 2;
    }
    morphface::check_abi();
    morphface::Mesh mesh = morphface::Mesh::load(argv[1]);
    const mf_repair_report r = mesh.repair();
    morphface::VerticesXd V = morphface::to_eigen_vertices(mesh);  // N x 3, row-major, no copy into the library
    // λ in squared mesh units: a few mean edge lengths squared smooths noise, not shape.
    const double edge = mesh.mean_edge_length();
    const double lambda = (argc > 3 ? std::atof(argv[3]) : 2.0) * edge * edge;

    const Eigen::SparseMatrix<double> L = morphface::to_eigen(mesh.laplacian(MF_LAPLACIAN_COTANGENT));
    const std::vector<double> areas = mesh.vertex_areas(MF_AREAS_VORONOI);
    const Eigen::Map<const Eigen::VectorXd> m(areas.data(), static_cast<Eigen::Index>(areas.size()));
    // L is negative semi-definite, so M - λL is symmetric positive definite.
    Eigen::SparseMatrix<double> A = -lambda * L;
    for (Eigen::Index i = 0; i < A.rows(); ++i) A.coeffRef(i, i) += m[i];
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(A);
    if (solver.info() != Eigen::Success) throw std::runtime_error("factorisation failed");
    const Eigen::MatrixXd smoothed = solver.solve(m.asDiagonal() * V);
    const double moved = (smoothed - V).rowwise().norm().mean();

    mesh.set_vertices(morphface::points_view(smoothed));  // column-major Eigen matrix, read in place
    mesh.save(argv[2]);
    std::printf("%s: %zu vertices (%zu repaired away), mean edge %.4g; smoothed with lambda %.3g, mean move %.4g -> %s\n",
                argv[1], mesh.vertex_count(), r.vertices_in - r.vertices_out, edge, lambda, moved, argv[2]);
    return moved > 0 && moved < edge ? 0 : 1;
} catch (const morphface::Error& e) {
    std::fprintf(stderr, "morphface error %d: %s\n", e.status(), e.what());
    return 1;
}
