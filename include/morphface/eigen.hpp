/* morphface: Eigen adapters for the C++ wrapper.
 *
 * Opt in with `#include <morphface/eigen.hpp>`, before or after
 * <morphface.hpp>: it includes <Eigen/Core> itself. (morphface.hpp also
 * includes this header when Eigen was included before it, as it always did;
 * define MORPHFACE_NO_EIGEN to prevent that.)
 */
#ifndef MORPHFACE_EIGEN_HPP
#define MORPHFACE_EIGEN_HPP

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include "../morphface.hpp"

namespace morphface {
/** A view of an N x 3 Eigen matrix (row- or column-major, blocks and maps too). */
template <typename Derived> mf_points_view points_view(const Eigen::DenseBase<Derived>& m) {
    using S = typename Derived::Scalar;
    if (m.cols() != 3) throw Error(MF_ERROR_INVALID_ARGUMENT, "an Eigen points matrix must have 3 columns");
    return mf_points_view{m.derived().data(), static_cast<std::size_t>(m.rows()),
                          static_cast<std::size_t>(m.derived().rowStride()) * sizeof(S),
                          static_cast<std::size_t>(m.derived().colStride()) * sizeof(S), detail::scalar_type<S>()};
}
/** A writable view of an N x 3 Eigen matrix. */
template <typename Derived> mf_points_buffer points_buffer(Eigen::DenseBase<Derived>& m) {
    using S = typename Derived::Scalar;
    if (m.cols() != 3) throw Error(MF_ERROR_INVALID_ARGUMENT, "an Eigen points matrix must have 3 columns");
    return mf_points_buffer{m.derived().data(), static_cast<std::size_t>(m.rows()),
                            static_cast<std::size_t>(m.derived().rowStride()) * sizeof(S),
                            static_cast<std::size_t>(m.derived().colStride()) * sizeof(S), detail::scalar_type<S>()};
}
/** A view of an F x 3 Eigen matrix of 32-bit indices. */
template <typename Derived> mf_indices_view indices_view(const Eigen::DenseBase<Derived>& f) {
    using I = typename Derived::Scalar;
    if (f.cols() != 3) throw Error(MF_ERROR_INVALID_ARGUMENT, "an Eigen triangle matrix must have 3 columns");
    return mf_indices_view{f.derived().data(), static_cast<std::size_t>(f.rows()),
                           static_cast<std::size_t>(f.derived().rowStride()) * sizeof(I),
                           static_cast<std::size_t>(f.derived().colStride()) * sizeof(I), detail::index_type<I>()};
}
using VerticesXd = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using TrianglesXi = Eigen::Matrix<std::int32_t, Eigen::Dynamic, 3, Eigen::RowMajor>;
/** A mesh from Eigen V (N x 3, float or double) and F (F x 3, int32 or uint32). */
template <typename DV, typename DF> Mesh from_eigen(const Eigen::DenseBase<DV>& V, const Eigen::DenseBase<DF>& F) {
    return Mesh(points_view(V), indices_view(F));
}
inline VerticesXd to_eigen_vertices(const Mesh& mesh) {
    VerticesXd V(static_cast<Eigen::Index>(mesh.vertex_count()), 3);
    mesh.get_vertices(points_buffer(V));
    return V;
}
inline TrianglesXi to_eigen_triangles(const Mesh& mesh) {
    TrianglesXi F(static_cast<Eigen::Index>(mesh.triangle_count()), 3);
    check(mf_mesh_get_triangles(mesh.get(), mf_indices_buffer{F.data(), static_cast<std::size_t>(F.rows()), 12, 4, MF_INDEX_INT32}));
    return F;
}
}  // namespace morphface
namespace morphface {
/** The Laplacian as an Eigen sparse matrix (same convention as Mesh::laplacian). */
inline Eigen::SparseMatrix<double, Eigen::RowMajor> to_eigen(const Csr& c) {
    std::vector<Eigen::Triplet<double>> t;
    t.reserve(c.values.size());
    for (std::size_t i = 0; i < c.rows; ++i)
        for (std::size_t k = c.row_offsets[i]; k < c.row_offsets[i + 1]; ++k)
            t.emplace_back(static_cast<int>(i), static_cast<int>(c.columns[k]), c.values[k]);
    Eigen::SparseMatrix<double, Eigen::RowMajor> m(static_cast<Eigen::Index>(c.rows), static_cast<Eigen::Index>(c.rows));
    m.setFromTriplets(t.begin(), t.end());
    return m;
}
}  // namespace morphface

#endif /* MORPHFACE_EIGEN_HPP */
