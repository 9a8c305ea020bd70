/* morphface: OpenCV adapters for the C++ wrapper.
 *
 * Opt in with `#include <morphface/opencv.hpp>`, before or after
 * <morphface.hpp>: it includes <opencv2/core.hpp> itself. (morphface.hpp also
 * includes this header when OpenCV was included before it, as it always did;
 * define MORPHFACE_NO_OPENCV to prevent that.)
 */
#ifndef MORPHFACE_OPENCV_HPP
#define MORPHFACE_OPENCV_HPP

#include <opencv2/core.hpp>
#include "../morphface.hpp"

namespace morphface {
/** A view of points in a cv::Mat: CV_32FC3/CV_64FC3 (N x 1 or 1 x N), or an
 *  N x 3 single-channel CV_32F/CV_64F matrix. Rows may be padded. */
inline mf_points_view points_view(const cv::Mat& m) {
    const int depth = m.depth();
    if (depth != CV_32F && depth != CV_64F) throw Error(MF_ERROR_INVALID_ARGUMENT, "cv::Mat points must be CV_32F or CV_64F");
    const mf_scalar_type st = depth == CV_32F ? MF_SCALAR_FLOAT32 : MF_SCALAR_FLOAT64;
    const std::size_t es = m.elemSize1();
    if (m.channels() == 3) {
        if (m.cols == 1) return mf_points_view{m.data, static_cast<std::size_t>(m.rows), m.step[0], es, st};
        if (m.rows == 1) return mf_points_view{m.data, static_cast<std::size_t>(m.cols), 3 * es, es, st};
        if (m.isContinuous()) return mf_points_view{m.data, m.total(), 3 * es, es, st};
    } else if (m.channels() == 1 && m.cols == 3) {
        return mf_points_view{m.data, static_cast<std::size_t>(m.rows), m.step[0], es, st};
    }
    throw Error(MF_ERROR_INVALID_ARGUMENT, "cv::Mat points must be 3-channel N x 1 / 1 x N, or single-channel N x 3");
}
/** A view of triangles in an F x 3 CV_32S matrix (or F x 1 CV_32SC3). */
inline mf_indices_view indices_view(const cv::Mat& f) {
    if (f.depth() != CV_32S) throw Error(MF_ERROR_INVALID_ARGUMENT, "cv::Mat triangles must be CV_32S");
    if (f.channels() == 3 && f.cols == 1) return mf_indices_view{f.data, static_cast<std::size_t>(f.rows), f.step[0], 4, MF_INDEX_INT32};
    if (f.channels() == 1 && f.cols == 3) return mf_indices_view{f.data, static_cast<std::size_t>(f.rows), f.step[0], 4, MF_INDEX_INT32};
    throw Error(MF_ERROR_INVALID_ARGUMENT, "cv::Mat triangles must be F x 3 CV_32S or F x 1 CV_32SC3");
}
inline Mesh from_cv(const cv::Mat& vertices, const cv::Mat& triangles) { return Mesh(points_view(vertices), indices_view(triangles)); }
/** The vertices as an N x 1 CV_64FC3 matrix. */
inline cv::Mat to_cv_vertices(const Mesh& mesh) {
    cv::Mat m(static_cast<int>(mesh.vertex_count()), 1, CV_64FC3);
    mesh.get_vertices(mf_points_buffer{m.data, mesh.vertex_count(), m.step[0], sizeof(double), MF_SCALAR_FLOAT64});
    return m;
}
}  // namespace morphface

#endif /* MORPHFACE_OPENCV_HPP */
