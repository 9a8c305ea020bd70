/*
 * morphface: header-only C++17 wrapper over the C API in morphface.h.
 *
 * - RAII handles (morphface::Mesh), copyable (deep copy) and movable.
 * - Every failing call throws morphface::Error, which carries the mf_status
 *   and the library's message.
 * - Adapters for Eigen, OpenCV and PCL types are compiled only when that
 *   library's headers are included *before* this one:
 *     Eigen  (any Eigen header)        -> points_view(matrix), to_eigen(...)
 *     OpenCV (opencv2/core.hpp)        -> points_view(cv::Mat), to_cv_mat(...)
 *     PCL    (pcl/point_cloud.h, ...)  -> points_view(cloud), from_pcl(...), to_pcl(...)
 *   The views read the caller's memory in place (no copy on the caller's
 *   side); the library copies what it keeps.
 *
 * Units are those of the data; coordinates are right-handed; triangles are
 * counter-clockwise around their normal.
 */
#ifndef MORPHFACE_HPP
#define MORPHFACE_HPP

#include "morphface.h"

#include <array>
#include <climits>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace morphface {

/** A failed library call: the status code and the library's message. */
class Error : public std::runtime_error {
public:
    Error(mf_status status, const std::string& message)
        : std::runtime_error(std::string(mf_status_name(status)) + ": " + message), status_(status) {}
    /** The MF_ERROR_* code. */
    mf_status status() const noexcept { return status_; }

private:
    mf_status status_;
};

/** Throws morphface::Error unless `status` is MF_OK. */
inline void check(mf_status status) {
    if (status != MF_OK) throw Error(status, mf_last_error_message());
}

/** Throws when the linked library's ABI differs from this header's. */
inline void check_abi() {
    if (mf_abi_version() != MF_ABI_VERSION)
        throw Error(MF_ERROR_UNSUPPORTED, "morphface library ABI " + std::to_string(mf_abi_version()) +
                                              " does not match header ABI " + std::to_string(MF_ABI_VERSION));
}

using Point = std::array<double, 3>;
using Triangle = std::array<std::uint32_t, 3>;

namespace detail {
template <typename T> constexpr mf_scalar_type scalar_type() {
    static_assert(std::is_same<T, float>::value || std::is_same<T, double>::value,
                  "morphface points are float or double");
    return std::is_same<T, float>::value ? MF_SCALAR_FLOAT32 : MF_SCALAR_FLOAT64;
}
template <typename T> constexpr mf_index_type index_type() {
    static_assert(sizeof(T) == 4 && std::is_integral<T>::value, "morphface indices are 32-bit integers");
    return std::is_signed<T>::value ? MF_INDEX_INT32 : MF_INDEX_UINT32;
}
}  // namespace detail

/** A view of `count` points, x y z interleaved with `point_stride` bytes between points. */
template <typename T>
mf_points_view points_view(const T* xyz, std::size_t count, std::size_t point_stride = 3 * sizeof(T),
                           std::size_t coord_stride = sizeof(T)) {
    return mf_points_view{xyz, count, point_stride, coord_stride, detail::scalar_type<T>()};
}

/** A writable view of `count` points, laid out as in points_view. */
template <typename T>
mf_points_buffer points_buffer(T* xyz, std::size_t count, std::size_t point_stride = 3 * sizeof(T),
                               std::size_t coord_stride = sizeof(T)) {
    return mf_points_buffer{xyz, count, point_stride, coord_stride, detail::scalar_type<T>()};
}

/** A view of `count` triangles of 3 indices, `triangle_stride` bytes apart. */
template <typename I>
mf_indices_view indices_view(const I* idx, std::size_t count, std::size_t triangle_stride = 3 * sizeof(I),
                             std::size_t index_stride = sizeof(I)) {
    return mf_indices_view{idx, count, triangle_stride, index_stride, detail::index_type<I>()};
}

inline mf_points_view points_view(const std::vector<Point>& p) { return points_view(p.empty() ? nullptr : p[0].data(), p.size()); }
inline mf_indices_view indices_view(const std::vector<Triangle>& t) { return indices_view(t.empty() ? nullptr : t[0].data(), t.size()); }

/** A sparse matrix in CSR form (row i: columns[row_offsets[i] .. row_offsets[i+1]]). */
struct Csr {
    std::size_t rows = 0;
    std::vector<std::size_t> row_offsets;
    std::vector<std::uint32_t> columns;
    std::vector<double> values;
};

/** An owned triangle mesh (positions double, indices uint32). */
class Mesh {
public:
    Mesh() = default;
    /** Takes ownership of a handle from the C API. */
    explicit Mesh(mf_mesh* adopt) noexcept : h_(adopt) {}
    /** Copies vertices and triangles from caller memory and validates them. */
    Mesh(const mf_points_view& vertices, const mf_indices_view& triangles) { check(mf_mesh_create(vertices, triangles, &h_)); }
    Mesh(const std::vector<Point>& vertices, const std::vector<Triangle>& triangles)
        : Mesh(points_view(vertices), indices_view(triangles)) {}
    Mesh(const Mesh& other) {
        if (other.h_) check(mf_mesh_clone(other.h_, &h_));
    }
    Mesh(Mesh&& other) noexcept : h_(other.h_) { other.h_ = nullptr; }
    Mesh& operator=(Mesh other) noexcept {
        std::swap(h_, other.h_);
        return *this;
    }
    ~Mesh() { mf_mesh_destroy(h_); }

    /** Loads PLY, OBJ, OFF, STL or VRML 2.0 (by extension), unrepaired. */
    static Mesh load(const std::string& path) {
        mf_mesh* h = nullptr;
        check(mf_mesh_load(path.c_str(), &h));
        return Mesh(h);
    }
    /** Loads a scan: a mesh file as load() does, or a point cloud (.pcd, or a
     *  mesh file without faces) triangulated (mf_scan_load). */
    static Mesh load_scan(const std::string& path, double max_edge_ratio = 0.0) {
        mf_mesh* h = nullptr;
        check(mf_scan_load(path.c_str(), max_edge_ratio, &h));
        return Mesh(h);
    }
    /** Saves by extension; flags: MF_SAVE_ASCII, MF_SAVE_FLOAT32. Atomic. */
    void save(const std::string& path, std::uint32_t flags = 0) const { check(mf_mesh_save(h_, path.c_str(), flags)); }

    mf_mesh* get() const noexcept { return h_; }
    mf_mesh* release() noexcept { return std::exchange(h_, nullptr); }
    explicit operator bool() const noexcept { return h_ != nullptr; }

    std::size_t vertex_count() const {
        std::size_t v = 0;
        check(mf_mesh_get_counts(h_, &v, nullptr));
        return v;
    }
    std::size_t triangle_count() const {
        std::size_t t = 0;
        check(mf_mesh_get_counts(h_, nullptr, &t));
        return t;
    }
    /** Vertex colours, R G B A bytes per vertex; empty when the mesh has none. */
    std::vector<std::array<std::uint8_t, 4>> colors() const {
        std::uint32_t has = 0;
        check(mf_mesh_get_colors(h_, nullptr, 0, &has));
        if (!has) return {};
        std::vector<std::array<std::uint8_t, 4>> c(vertex_count());
        check(mf_mesh_get_colors(h_, c.empty() ? nullptr : c[0].data(), 4 * c.size(), &has));
        return c;
    }
    /** Sets the vertex colours (one per vertex), or removes them (empty). */
    void set_colors(const std::vector<std::array<std::uint8_t, 4>>& c) {
        check(mf_mesh_set_colors(h_, c.empty() ? nullptr : c[0].data(), c.size()));
    }
    std::vector<Point> vertices() const {
        std::vector<Point> p(vertex_count());
        check(mf_mesh_get_vertices(h_, points_buffer(p.empty() ? nullptr : p[0].data(), p.size())));
        return p;
    }
    /** Writes the vertices into caller memory (count must equal vertex_count()). */
    void get_vertices(const mf_points_buffer& out) const { check(mf_mesh_get_vertices(h_, out)); }
    /** Replaces the vertex positions (same count), keeping the triangles. */
    void set_vertices(const mf_points_view& v) { check(mf_mesh_set_vertices(h_, v)); }
    std::vector<Triangle> triangles() const {
        std::vector<Triangle> t(triangle_count());
        check(mf_mesh_get_triangles(h_, mf_indices_buffer{t.empty() ? nullptr : t[0].data(), t.size(), 12, 4, MF_INDEX_UINT32}));
        return t;
    }
    void validate() const { check(mf_mesh_validate(h_)); }

    /** Repairs in place; `options` nullptr means defaults. */
    mf_repair_report repair(const mf_repair_options* options = nullptr) {
        mf_repair_report r{};
        r.struct_size = sizeof r;
        check(mf_mesh_repair(h_, options, &r));
        return r;
    }
    std::vector<Point> vertex_normals(mf_normal_weighting w = MF_NORMALS_ANGLE) const {
        std::vector<Point> n(vertex_count());
        check(mf_mesh_vertex_normals(h_, w, points_buffer(n.empty() ? nullptr : n[0].data(), n.size())));
        return n;
    }
    std::vector<Point> face_normals() const {
        std::vector<Point> n(triangle_count());
        check(mf_mesh_face_normals(h_, points_buffer(n.empty() ? nullptr : n[0].data(), n.size())));
        return n;
    }
    std::vector<double> face_areas() const {
        std::vector<double> a(triangle_count());
        check(mf_mesh_face_areas(h_, a.data(), a.size()));
        return a;
    }
    std::vector<double> vertex_areas(mf_area_kind kind = MF_AREAS_VORONOI) const {
        std::vector<double> a(vertex_count());
        check(mf_mesh_vertex_areas(h_, kind, a.data(), a.size()));
        return a;
    }
    std::pair<Point, Point> bounding_box() const {
        std::pair<Point, Point> b;
        check(mf_mesh_bounding_box(h_, b.first.data(), b.second.data()));
        return b;
    }
    double mean_edge_length() const {
        double l = 0;
        check(mf_mesh_mean_edge_length(h_, &l));
        return l;
    }
    mf_topology_info topology() const {
        mf_topology_info t{};
        t.struct_size = sizeof t;
        check(mf_mesh_topology(h_, &t));
        return t;
    }
    /** Component of every vertex (0 = largest). */
    std::vector<std::uint32_t> components(std::size_t* count = nullptr) const {
        std::vector<std::uint32_t> labels(vertex_count());
        check(mf_mesh_components(h_, labels.data(), labels.size(), count));
        return labels;
    }
    /** Ordered boundary loops, each starting at its smallest vertex. */
    std::vector<std::vector<std::uint32_t>> boundary_loops() const {
        std::size_t loops = 0, verts = 0;
        check(mf_mesh_boundary_loops(h_, nullptr, 0, nullptr, 0, &loops, &verts));
        std::vector<std::size_t> offsets(loops + 1);
        std::vector<std::uint32_t> flat(verts);
        check(mf_mesh_boundary_loops(h_, offsets.data(), offsets.size(), flat.data(), flat.size(), &loops, &verts));
        std::vector<std::vector<std::uint32_t>> out(loops);
        for (std::size_t i = 0; i < loops; ++i) out[i].assign(flat.begin() + offsets[i], flat.begin() + offsets[i + 1]);
        return out;
    }
    /** The uniform or cotangent Laplacian (off-diagonal = positive weights, rows sum to 0). */
    Csr laplacian(mf_laplacian_kind kind = MF_LAPLACIAN_COTANGENT) const {
        Csr c;
        std::size_t nnz = 0;
        check(mf_mesh_laplacian(h_, kind, nullptr, 0, nullptr, nullptr, 0, &c.rows, &nnz));
        c.row_offsets.resize(c.rows + 1);
        c.columns.resize(nnz);
        c.values.resize(nnz);
        check(mf_mesh_laplacian(h_, kind, c.row_offsets.data(), c.row_offsets.size(), c.columns.data(), c.values.data(),
                                nnz, &c.rows, &nnz));
        return c;
    }

private:
    mf_mesh* h_ = nullptr;
};

/** One closest-point result. `feature` is MF_FEATURE_NONE when nothing was found. */
struct ClosestPoint {
    Point point{};
    double distance = 0;
    std::uint32_t triangle = UINT32_MAX;
    std::array<double, 3> barycentric{};
    mf_feature feature = MF_FEATURE_NONE;
    bool on_boundary = false;
};

/** An exact closest-point index (BVH) over a mesh; immutable, thread-safe to query. */
class SurfaceIndex {
public:
    explicit SurfaceIndex(const Mesh& mesh) { check(mf_surface_index_create(mesh.get(), &h_)); }
    SurfaceIndex(const SurfaceIndex&) = delete;
    SurfaceIndex& operator=(const SurfaceIndex&) = delete;
    SurfaceIndex(SurfaceIndex&& o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
    SurfaceIndex& operator=(SurfaceIndex&& o) noexcept {
        if (this != &o) {
            mf_surface_index_destroy(h_);
            h_ = std::exchange(o.h_, nullptr);
        }
        return *this;
    }
    ~SurfaceIndex() { mf_surface_index_destroy(h_); }
    const mf_surface_index* get() const noexcept { return h_; }

    /** Closest points of `queries` (any points view), within `max_distance` (INFINITY: no limit). */
    std::vector<ClosestPoint> closest(const mf_points_view& queries, double max_distance = INFINITY) const {
        const std::size_t n = queries.count;
        std::vector<Point> pts(n);
        std::vector<double> dist(n), bary(3 * n);
        std::vector<std::uint32_t> tri(n);
        std::vector<mf_feature> feat(n);
        std::vector<std::uint8_t> rim(n);
        mf_closest_points_out out{};
        out.struct_size = sizeof out;
        out.points = points_buffer(n ? pts[0].data() : nullptr, n);
        out.distances = dist.data();
        out.triangles = tri.data();
        out.barycentric = bary.data();
        out.features = feat.data();
        out.on_boundary = rim.data();
        check(mf_surface_index_closest_points(h_, queries, max_distance, &out));
        std::vector<ClosestPoint> r(n);
        for (std::size_t i = 0; i < n; ++i)
            r[i] = ClosestPoint{pts[i], dist[i], tri[i], {bary[3 * i], bary[3 * i + 1], bary[3 * i + 2]}, feat[i], rim[i] != 0};
        return r;
    }
    std::vector<ClosestPoint> closest(const std::vector<Point>& queries, double max_distance = INFINITY) const {
        return closest(points_view(queries), max_distance);
    }

private:
    mf_surface_index* h_ = nullptr;
};

/** A kd-tree over points; immutable, thread-safe to query. */
class PointIndex {
public:
    explicit PointIndex(const mf_points_view& points) { check(mf_point_index_create(points, &h_)); }
    explicit PointIndex(const std::vector<Point>& points) : PointIndex(points_view(points)) {}
    PointIndex(const PointIndex&) = delete;
    PointIndex& operator=(const PointIndex&) = delete;
    PointIndex(PointIndex&& o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
    PointIndex& operator=(PointIndex&& o) noexcept {
        if (this != &o) {
            mf_point_index_destroy(h_);
            h_ = std::exchange(o.h_, nullptr);
        }
        return *this;
    }
    ~PointIndex() { mf_point_index_destroy(h_); }
    const mf_point_index* get() const noexcept { return h_; }
    /** The k nearest points of each query: indices and distances, k per query, closest first. */
    void nearest(const mf_points_view& queries, std::size_t k, std::vector<std::uint32_t>& indices,
                 std::vector<double>& distances) const {
        indices.resize(queries.count * k);
        distances.resize(queries.count * k);
        check(mf_point_index_nearest(h_, queries, k, indices.data(), distances.data()));
    }

private:
    mf_point_index* h_ = nullptr;
};

/** Applies a similarity to one point. */
inline Point apply(const mf_similarity& t, const Point& p) {
    Point q{};
    for (int r = 0; r < 3; ++r)
        q[r] = t.scale * (t.rotation[3 * r] * p[0] + t.rotation[3 * r + 1] * p[1] + t.rotation[3 * r + 2] * p[2]) +
               t.translation[r];
    return q;
}

/** Umeyama: the similarity (or rigid motion) taking src onto dst. */
inline mf_similarity similarity_from_points(const mf_points_view& src, const mf_points_view& dst, bool with_scale,
                                            const double* weights = nullptr) {
    mf_similarity t{};
    check(mf_similarity_from_points(src, dst, weights, with_scale ? 1 : 0, &t));
    return t;
}

/** Landmark alignment robust to wrong landmarks; `inliers` receives one flag per landmark. */
inline mf_similarity similarity_from_landmarks(const std::vector<Point>& src, const std::vector<Point>& dst,
                                               bool with_scale, std::vector<std::uint8_t>* inliers = nullptr) {
    mf_similarity t{};
    std::vector<std::uint8_t> flags(src.size());
    check(mf_similarity_from_landmarks_robust(points_view(src), points_view(dst), with_scale ? 1 : 0, &t, flags.data(),
                                              nullptr));
    if (inliers) *inliers = flags;
    return t;
}

/** ICP of `source` onto a surface; `options` nullptr means defaults. */
inline mf_similarity icp(const mf_points_view& source, const SurfaceIndex& target, const mf_icp_options* options = nullptr,
                         const mf_similarity* initial = nullptr, mf_icp_report* report = nullptr) {
    mf_similarity t{};
    mf_icp_report r{};
    r.struct_size = sizeof r;
    check(mf_icp(source, target.get(), options, initial, &t, &r));
    if (report) *report = r;
    return t;
}

/** A registration template (mesh, landmark vertices, regions, optional shape prior). */
class Template {
public:
    /** The built-in ICT neutral face with its 68 landmarks and the ICT shape prior. */
    static Template default_ict() {
        Template t;
        check(mf_template_create_default(&t.h_));
        return t;
    }
    /** A template from a mesh and its landmark vertices (UINT32_MAX where there is none). */
    Template(const Mesh& mesh, const std::vector<std::uint32_t>& landmarks) {
        check(mf_template_create(mesh.get(), landmarks.data(), landmarks.size(), &h_));
    }
    Template(Template&& o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
    Template& operator=(Template&& o) noexcept {
        if (this != &o) {
            mf_template_destroy(h_);
            h_ = std::exchange(o.h_, nullptr);
        }
        return *this;
    }
    Template(const Template&) = delete;
    Template& operator=(const Template&) = delete;
    ~Template() { mf_template_destroy(h_); }
    const mf_template* get() const noexcept { return h_; }

private:
    Template() = default;
    mf_template* h_ = nullptr;
};

/** The result of a registration. */
class Registration {
public:
    explicit Registration(mf_registration* adopt) noexcept : h_(adopt) {}
    Registration(Registration&& o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
    Registration& operator=(Registration&& o) noexcept {
        if (this != &o) {
            mf_registration_destroy(h_);
            h_ = std::exchange(o.h_, nullptr);
        }
        return *this;
    }
    Registration(const Registration&) = delete;
    Registration& operator=(const Registration&) = delete;
    ~Registration() { mf_registration_destroy(h_); }
    /** Template topology, in the scan's frame and units. */
    Mesh mesh() const {
        mf_mesh* m = nullptr;
        check(mf_registration_get_mesh(h_, &m));
        return Mesh(m);
    }
    /** v_corresp: one flag per template vertex. */
    std::vector<std::uint8_t> corresponded(std::size_t vertices) const {
        std::vector<std::uint8_t> f(vertices);
        check(mf_registration_get_vertices(h_, f.data(), nullptr, f.size()));
        return f;
    }
    mf_registration_metrics metrics() const {
        mf_registration_metrics m{};
        m.struct_size = sizeof m;
        check(mf_registration_get_metrics(h_, &m));
        return m;
    }

private:
    mf_registration* h_ = nullptr;
};

/** Registers `templ` onto `scan` given the scan's landmarks in the template's order; with
    none (an empty vector) they are found in the scan first (see `mf_detect_landmarks`). */
inline Registration register_scan(const Template& templ, const Mesh& scan, const std::vector<Point>& landmarks,
                                  const mf_registration_options* options = nullptr) {
    mf_registration* r = nullptr;
    check(mf_register(templ.get(), scan.get(), points_view(landmarks), options, &r));
    return Registration(r);
}

/** Identity and expression coefficients, in standard deviations of the model. */
struct Coefficients {
    std::vector<double> identity;
    std::vector<double> expression;
};

/** A fitted model instance: coefficients, face, per-vertex posterior sd, pose. */
class ModelFit {
public:
    explicit ModelFit(mf_fit* adopt) noexcept : h_(adopt) {}
    ModelFit(ModelFit&& o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
    ModelFit& operator=(ModelFit&& o) noexcept {
        if (this != &o) {
            mf_fit_destroy(h_);
            h_ = std::exchange(o.h_, nullptr);
        }
        return *this;
    }
    ModelFit(const ModelFit&) = delete;
    ModelFit& operator=(const ModelFit&) = delete;
    ~ModelFit() { mf_fit_destroy(h_); }
    /** The fitted (or reconstructed) face in the data's frame. */
    Mesh mesh() const {
        mf_mesh* m = nullptr;
        check(mf_fit_get_mesh(h_, &m));
        return Mesh(m);
    }
    Coefficients coefficients() const {
        std::size_t ni = 0, ne = 0;
        check(mf_fit_get_coefficients(h_, nullptr, 0, nullptr, 0, &ni, &ne));
        Coefficients c{std::vector<double>(ni), std::vector<double>(ne)};
        check(mf_fit_get_coefficients(h_, c.identity.data(), ni, c.expression.data(), ne, nullptr, nullptr));
        return c;
    }
    /** Posterior RMS uncertainty of every vertex (data units). */
    std::vector<double> vertex_sd(std::size_t vertices) const {
        std::vector<double> sd(vertices);
        check(mf_fit_get_vertex_sd(h_, sd.data(), sd.size()));
        return sd;
    }
    mf_fit_summary summary() const {
        mf_fit_summary s{};
        s.struct_size = sizeof s;
        check(mf_fit_get_summary(h_, &s));
        return s;
    }
    mf_fit* get() const noexcept { return h_; }

private:
    mf_fit* h_ = nullptr;
};

/** A two-PCA morphable model. Read-only after creation: share it across threads. */
class Model {
public:
    explicit Model(mf_model* adopt) noexcept : h_(adopt) {}
    Model(Model&& o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
    Model& operator=(Model&& o) noexcept {
        if (this != &o) {
            mf_model_destroy(h_);
            h_ = std::exchange(o.h_, nullptr);
        }
        return *this;
    }
    Model(const Model&) = delete;
    Model& operator=(const Model&) = delete;
    ~Model() { mf_model_destroy(h_); }

    static Model load(const std::string& path) {
        mf_model* m = nullptr;
        check(mf_model_load(path.c_str(), &m));
        return Model(m);
    }
    /** The ICT face model archive as a model (centimetres). */
    static Model import_ict(const std::string& npz_path, double expression_sd = 0.5) {
        mf_model* m = nullptr;
        check(mf_model_import_ict(npz_path.c_str(), expression_sd, &m));
        return Model(m);
    }
    /** Builds from registered meshes in one topology; "neutral" marks each identity's neutral face. */
    static Model build(const std::vector<const Mesh*>& meshes, const std::vector<std::string>& identities,
                       const std::vector<std::string>& expressions, const mf_model_build_options* options = nullptr) {
        if (identities.size() != meshes.size() || expressions.size() != meshes.size())
            throw Error(MF_ERROR_INVALID_ARGUMENT, "one identity and one expression per mesh");
        std::vector<const mf_mesh*> h;
        std::vector<const char*> id, ex;
        for (std::size_t i = 0; i < meshes.size(); ++i) {
            h.push_back(meshes[i]->get());
            id.push_back(identities[i].c_str());
            ex.push_back(expressions[i].c_str());
        }
        mf_model* m = nullptr;
        check(mf_model_build(h.data(), id.data(), ex.data(), h.size(), options, &m));
        return Model(m);
    }
    void save(const std::string& path) const { check(mf_model_save(h_, path.c_str())); }
    mf_model_info info() const {
        mf_model_info i{};
        i.struct_size = sizeof i;
        check(mf_model_get_info(h_, &i));
        return i;
    }
    void set_landmarks(const std::vector<std::uint32_t>& vertices) {
        check(mf_model_set_landmarks(h_, vertices.data(), vertices.size()));
    }
    /** The face of `c` (missing coefficients are 0; expression 0 is neutral). */
    Mesh instance(const Coefficients& c) const {
        mf_mesh* m = nullptr;
        check(mf_model_instance(h_, c.identity.data(), c.identity.size(), c.expression.data(), c.expression.size(), &m));
        return Mesh(m);
    }
    Coefficients random_coefficients(std::uint64_t seed) const {
        auto i = info();
        Coefficients c{std::vector<double>(i.identity_components), std::vector<double>(i.expression_components)};
        check(mf_model_random_coefficients(h_, seed, c.identity.data(), c.identity.size(), c.expression.data(),
                                           c.expression.size()));
        return c;
    }
    /** The per-vertex colour (RGB in [0, 1], 3 per vertex) of colour coefficients `c`; throws without a colour model. */
    std::vector<double> colour(const std::vector<double>& c = {}) const {
        std::vector<double> rgb(3 * info().vertices);
        check(mf_model_get_colour(h_, c.empty() ? nullptr : c.data(), c.size(), rgb.data(), rgb.size()));
        return rgb;
    }
    /** Colour coefficients fitted to `rgb` (3 per vertex in [0, 1]) at the observed vertices (all when empty). */
    std::vector<double> fit_colour(const std::vector<double>& rgb, const std::vector<std::uint32_t>& observed = {},
                                   double* rms = nullptr) const {
        std::vector<double> c(info().colour_components);
        std::size_t needed = 0;
        check(mf_model_fit_colour(h_, rgb.data(), rgb.size() / 3, observed.empty() ? nullptr : observed.data(),
                                  observed.size(), c.empty() ? nullptr : c.data(), c.size(), &needed, rms));
        return c;
    }
    /** Fits to a mesh in the model's topology from the observed vertices (all when empty). */
    ModelFit fit(const Mesh& mesh, const std::vector<std::uint32_t>& observed = {},
                 const mf_fit_options* options = nullptr) const {
        mf_fit* f = nullptr;
        check(mf_model_fit(h_, mesh.get(), observed.empty() ? nullptr : observed.data(), observed.size(), options, &f));
        return ModelFit(f);
    }
    /** Replaces the unobserved part of a registered face with the model, blended at the seam. */
    ModelFit reconstruct(const Mesh& mesh, const std::vector<std::uint32_t>& observed, std::uint32_t blend_rings = 4,
                         const mf_fit_options* options = nullptr) const {
        mf_fit* f = nullptr;
        check(mf_model_reconstruct(h_, mesh.get(), observed.data(), observed.size(), blend_rings, options, &f));
        return ModelFit(f);
    }
    mf_model* get() const noexcept { return h_; }

private:
    mf_model* h_ = nullptr;
};

/** Landmarks from a file (text x y z, .pp, .lm3, .bnd); missing ones are NaN. */
inline std::vector<Point> load_landmarks(const std::string& path) {
    std::size_t n = 0;
    check(mf_landmarks_load(path.c_str(), nullptr, 0, &n));
    std::vector<Point> p(n);
    check(mf_landmarks_load(path.c_str(), n ? p[0].data() : nullptr, n, &n));
    return p;
}

}  // namespace morphface

/* Adapters (opt in: <morphface/eigen.hpp>, <morphface/opencv.hpp>,
 * <morphface/pcl.hpp>); included here too when the library came first, as
 * before those headers existed. */
#if defined(EIGEN_WORLD_VERSION) && !defined(MORPHFACE_NO_EIGEN)
#include "morphface/eigen.hpp"
#endif
#if defined(CV_VERSION_MAJOR) && !defined(MORPHFACE_NO_OPENCV)
#include "morphface/opencv.hpp"
#endif
#if defined(PCL_VERSION) && !defined(MORPHFACE_NO_PCL)
#include "morphface/pcl.hpp"
#endif

#endif /* MORPHFACE_HPP */
