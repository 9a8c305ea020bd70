// The C API with bad input: every entry point gets NULLs, wrong sizes, bad
// strides, NaNs, out-of-range indices or unknown enum values, and must
// answer with the documented status and a message, never crash.
#include "test_support.hpp"

#include <morphface.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>

namespace {

const double kSquare[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
const std::uint32_t kTris[] = {0, 1, 2, 0, 2, 3};

mf_points_view square_points() { return mf_points_view{kSquare, 4, 24, 8, MF_SCALAR_FLOAT64}; }
mf_indices_view square_tris() { return mf_indices_view{kTris, 2, 12, 4, MF_INDEX_UINT32}; }

std::string last() { return mf_last_error_message(); }

mf_mesh* square() {
    mf_mesh* m = nullptr;
    EXPECT_EQ(mf_mesh_create(square_points(), square_tris(), &m), MF_OK) << last();
    return m;
}

std::string write_file(const std::string& name, const std::string& content) {
    auto p = std::filesystem::temp_directory_path() / ("morphface-capi-" + std::to_string(::getpid()) + "-" + name);
    std::ofstream(p, std::ios::binary) << content;
    return p.string();
}

TEST(CApi, VersionMatchesHeader) {
    EXPECT_EQ(mf_abi_version(), static_cast<std::uint32_t>(MF_ABI_VERSION));
    const std::string v = std::to_string(MF_VERSION_MAJOR) + "." + std::to_string(MF_VERSION_MINOR) + "." +
                          std::to_string(MF_VERSION_PATCH);
    EXPECT_EQ(std::string(mf_version_string()), v);
    EXPECT_STREQ(mf_status_name(MF_ERROR_PARSE), "MF_ERROR_PARSE");
    EXPECT_STREQ(mf_status_name(12345), "MF_UNKNOWN_STATUS");
}

TEST(CApi, CreateRejectsBadViews) {
    mf_mesh* m = nullptr;
    EXPECT_EQ(mf_mesh_create(square_points(), square_tris(), nullptr), MF_ERROR_NULL_ARGUMENT);
    auto p = square_points();
    p.data = nullptr;
    EXPECT_EQ(mf_mesh_create(p, square_tris(), &m), MF_ERROR_NULL_ARGUMENT);
    EXPECT_NE(last().find("vertices.data"), std::string::npos) << last();
    p = square_points();
    p.point_stride = 0;
    EXPECT_EQ(mf_mesh_create(p, square_tris(), &m), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(last().find("non-zero"), std::string::npos) << last();
    p = square_points();
    p.point_stride = 8;  // overlapping points
    EXPECT_EQ(mf_mesh_create(p, square_tris(), &m), MF_ERROR_INVALID_ARGUMENT);
    p = square_points();
    p.scalar_type = 42;
    EXPECT_EQ(mf_mesh_create(p, square_tris(), &m), MF_ERROR_INVALID_ARGUMENT);
    p = square_points();
    p.count = std::numeric_limits<std::size_t>::max();  // a negative count cast to size_t
    EXPECT_EQ(mf_mesh_create(p, square_tris(), &m), MF_ERROR_INVALID_ARGUMENT);
    auto t = square_tris();
    t.index_type = 0;
    EXPECT_EQ(mf_mesh_create(square_points(), t, &m), MF_ERROR_INVALID_ARGUMENT);
    t = square_tris();
    t.triangle_stride = 0;
    EXPECT_EQ(mf_mesh_create(square_points(), t, &m), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(m, nullptr) << "no output on failure";
}

TEST(CApi, CreateRejectsInvalidMeshes) {
    mf_mesh* m = nullptr;
    const std::uint32_t out_of_range[] = {0, 1, 7};
    EXPECT_EQ(mf_mesh_create(square_points(), mf_indices_view{out_of_range, 1, 12, 4, MF_INDEX_UINT32}, &m),
              MF_ERROR_INVALID_MESH);
    EXPECT_NE(last().find("vertex 7"), std::string::npos) << last();
    const std::int32_t negative[] = {0, -1, 2};
    EXPECT_EQ(mf_mesh_create(square_points(), mf_indices_view{negative, 1, 12, 4, MF_INDEX_INT32}, &m),
              MF_ERROR_INVALID_MESH);
    double nan_pts[12];
    std::memcpy(nan_pts, kSquare, sizeof nan_pts);
    nan_pts[4] = std::nan("");
    EXPECT_EQ(mf_mesh_create(mf_points_view{nan_pts, 4, 24, 8, MF_SCALAR_FLOAT64}, square_tris(), &m),
              MF_ERROR_INVALID_MESH);
    EXPECT_NE(last().find("non-finite"), std::string::npos) << last();
    nan_pts[4] = std::numeric_limits<double>::infinity();
    EXPECT_EQ(mf_mesh_create(mf_points_view{nan_pts, 4, 24, 8, MF_SCALAR_FLOAT64}, square_tris(), &m),
              MF_ERROR_INVALID_MESH);
    EXPECT_EQ(mf_mesh_create(mf_points_view{kSquare, 0, 24, 8, MF_SCALAR_FLOAT64},
                             mf_indices_view{nullptr, 0, 12, 4, MF_INDEX_UINT32}, &m),
              MF_ERROR_INVALID_MESH);
    EXPECT_NE(last().find("empty"), std::string::npos) << last();
    EXPECT_EQ(m, nullptr);
}

TEST(CApi, NullHandlesAreReported) {
    mf_mesh_destroy(nullptr);  // accepted
    std::size_t v = 0, t = 0;
    EXPECT_EQ(mf_mesh_get_counts(nullptr, &v, &t), MF_ERROR_NULL_ARGUMENT);
    EXPECT_NE(last().find("'mesh'"), std::string::npos);
    EXPECT_EQ(mf_mesh_validate(nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_repair(nullptr, nullptr, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_clone(nullptr, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_save(nullptr, "x.ply", 0), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_load(nullptr, nullptr), MF_ERROR_NULL_ARGUMENT);
    double d[3];
    EXPECT_EQ(mf_mesh_bounding_box(nullptr, d, d), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_mean_edge_length(nullptr, d), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_face_areas(nullptr, d, 1), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_topology(nullptr, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_landmarks_load(nullptr, nullptr, 0, &v), MF_ERROR_NULL_ARGUMENT);
    mf_mesh* m = square();
    EXPECT_EQ(mf_mesh_bounding_box(m, nullptr, d), MF_OK);  // an array not wanted
    EXPECT_EQ(mf_mesh_mean_edge_length(m, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_topology(m, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_clone(m, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_repair_options_init(nullptr, sizeof(mf_repair_options)), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_get_counts(m, nullptr, nullptr), MF_OK);  // outputs are optional here
    mf_mesh_destroy(m);
}

// The one rule of output arrays (README, "The C API"): capacity at least the
// result, the result written at the start, a short array an error that writes
// nothing, NULL an output not wanted.
TEST(CApi, OutputBuffersMustFit) {
    mf_mesh* m = square();
    double out[15];
    std::fill(std::begin(out), std::end(out), -7.0);
    EXPECT_EQ(mf_mesh_get_vertices(m, mf_points_buffer{out, 3, 24, 8, MF_SCALAR_FLOAT64}), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(out[0], -7.0);
    EXPECT_EQ(mf_mesh_get_vertices(m, mf_points_buffer{nullptr, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    EXPECT_EQ(mf_mesh_get_vertices(m, mf_points_buffer{out, 5, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    EXPECT_EQ(0, std::memcmp(out, kSquare, sizeof kSquare));
    EXPECT_EQ(out[12], -7.0);  // room past the result is left alone
    float f[16];  // PCL-like: 16-byte stride
    EXPECT_EQ(mf_mesh_get_vertices(m, mf_points_buffer{f, 4, 16, 4, MF_SCALAR_FLOAT32}), MF_OK);
    EXPECT_EQ(f[8], 1.0f);
    EXPECT_EQ(f[9], 1.0f);
    std::uint32_t tri[6];
    EXPECT_EQ(mf_mesh_get_triangles(m, mf_indices_buffer{tri, 1, 12, 4, MF_INDEX_UINT32}), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(mf_mesh_get_triangles(m, mf_indices_buffer{tri, 2, 12, 4, MF_INDEX_UINT32}), MF_OK);
    EXPECT_EQ(0, std::memcmp(tri, kTris, sizeof tri));
    double areas[2];
    EXPECT_EQ(mf_mesh_face_areas(m, areas, 1), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(mf_mesh_face_areas(m, nullptr, 0), MF_OK);
    EXPECT_EQ(mf_mesh_face_areas(m, areas, 2), MF_OK);
    EXPECT_DOUBLE_EQ(areas[0] + areas[1], 1.0);
    double va[4];
    EXPECT_EQ(mf_mesh_vertex_areas(m, 7, va, 4), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_mesh_vertex_areas(m, MF_AREAS_VORONOI, va, 4), MF_OK);
    EXPECT_NEAR(va[0] + va[1] + va[2] + va[3], 1.0, 1e-15);
    EXPECT_EQ(mf_mesh_vertex_normals(m, 99, mf_points_buffer{out, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_mesh_vertex_normals(m, MF_NORMALS_ANGLE, mf_points_buffer{out, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    EXPECT_EQ(out[2], 1.0);
    mf_mesh_destroy(m);
}

TEST(CApi, SetVerticesKeepsTheMeshOnError) {
    mf_mesh* m = square();
    double moved[12];
    std::memcpy(moved, kSquare, sizeof moved);
    moved[0] = std::nan("");
    EXPECT_EQ(mf_mesh_set_vertices(m, mf_points_view{moved, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_ERROR_INVALID_MESH);
    EXPECT_EQ(mf_mesh_set_vertices(m, mf_points_view{moved, 3, 24, 8, MF_SCALAR_FLOAT64}), MF_ERROR_INVALID_ARGUMENT);
    double now[12];
    ASSERT_EQ(mf_mesh_get_vertices(m, mf_points_buffer{now, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    EXPECT_EQ(0, std::memcmp(now, kSquare, sizeof now));
    moved[0] = 2.5;
    EXPECT_EQ(mf_mesh_set_vertices(m, mf_points_view{moved, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    ASSERT_EQ(mf_mesh_get_vertices(m, mf_points_buffer{now, 4, 24, 8, MF_SCALAR_FLOAT64}), MF_OK);
    EXPECT_EQ(now[0], 2.5);
    mf_mesh_destroy(m);
}

TEST(CApi, SizeQueriesThenFill) {
    mf_mesh* m = square();
    std::size_t loops = 0, verts = 0;
    EXPECT_EQ(mf_mesh_boundary_loops(m, nullptr, 0, nullptr, 0, nullptr, &verts), MF_OK);  // counts optional
    EXPECT_EQ(verts, 4u);
    ASSERT_EQ(mf_mesh_boundary_loops(m, nullptr, 0, nullptr, 0, &loops, &verts), MF_OK);
    EXPECT_EQ(loops, 1u);
    EXPECT_EQ(verts, 4u);
    std::size_t offsets[2] = {99, 99};
    std::uint32_t loop[4];
    EXPECT_EQ(mf_mesh_boundary_loops(m, offsets, 1, loop, 4, &loops, &verts), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(mf_mesh_boundary_loops(m, offsets, 2, loop, 3, &loops, &verts), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(offsets[1], 99u);  // one short array: none written
    EXPECT_EQ(mf_mesh_boundary_loops(m, offsets, 2, nullptr, 4, &loops, &verts), MF_OK);  // offsets only
    EXPECT_EQ(offsets[1], 4u);
    ASSERT_EQ(mf_mesh_boundary_loops(m, offsets, 2, loop, 4, &loops, &verts), MF_OK);
    EXPECT_EQ(offsets[1], 4u);
    EXPECT_EQ(loop[0], 0u);
    EXPECT_EQ(loop[1], 1u);  // counter-clockwise, along the triangles' edges

    std::size_t rows = 0, nnz = 0;
    EXPECT_EQ(mf_mesh_laplacian(m, 5, nullptr, 0, nullptr, nullptr, 0, &rows, &nnz), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_mesh_laplacian(m, MF_LAPLACIAN_COTANGENT, nullptr, 0, nullptr, nullptr, 0, nullptr, &nnz), MF_OK);
    ASSERT_EQ(mf_mesh_laplacian(m, MF_LAPLACIAN_COTANGENT, nullptr, 0, nullptr, nullptr, 0, &rows, &nnz), MF_OK);
    EXPECT_EQ(rows, 4u);
    EXPECT_EQ(nnz, 4u + 2 * 5u);
    std::vector<std::size_t> ro(rows + 1);
    std::vector<std::uint32_t> col(nnz);
    std::vector<double> val(nnz);
    EXPECT_EQ(mf_mesh_laplacian(m, MF_LAPLACIAN_COTANGENT, ro.data(), rows, col.data(), val.data(), nnz, &rows, &nnz),
              MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(mf_mesh_laplacian(m, MF_LAPLACIAN_COTANGENT, ro.data(), rows + 1, col.data(), val.data(), nnz - 1, &rows,
                                &nnz),
              MF_ERROR_BUFFER_TOO_SMALL);
    ASSERT_EQ(mf_mesh_laplacian(m, MF_LAPLACIAN_COTANGENT, ro.data(), rows + 1, col.data(), val.data(), nnz, &rows, &nnz),
              MF_OK);
    // Square split along 0-2: the diagonal edge has two right angles opposite (weight 0), sides ½.
    EXPECT_EQ(ro[1], 4u);
    EXPECT_NEAR(val[1], 0.5, 1e-15);  // (0, 1)
    EXPECT_NEAR(val[2], 0.0, 1e-15);  // (0, 2)

    std::uint32_t labels[4];
    std::size_t comps = 0;
    EXPECT_EQ(mf_mesh_components(m, labels, 3, &comps), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(mf_mesh_components(m, labels, 4, &comps), MF_OK);
    EXPECT_EQ(comps, 1u);
    mf_mesh_destroy(m);
}

TEST(CApi, DegenerateTrianglesNeedARepair) {
    const double pts[] = {0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 1, 0};
    const std::uint32_t tris[] = {0, 1, 2, 0, 1, 3};
    mf_mesh* m = nullptr;
    ASSERT_EQ(mf_mesh_create(mf_points_view{pts, 4, 24, 8, MF_SCALAR_FLOAT64}, mf_indices_view{tris, 2, 12, 4, MF_INDEX_UINT32}, &m), MF_OK);
    std::size_t rows, nnz;
    EXPECT_EQ(mf_mesh_laplacian(m, MF_LAPLACIAN_COTANGENT, nullptr, 0, nullptr, nullptr, 0, &rows, &nnz), MF_ERROR_DEGENERATE);
    EXPECT_NE(last().find("triangle 0"), std::string::npos) << last();
    EXPECT_EQ(mf_mesh_laplacian(m, MF_LAPLACIAN_UNIFORM, nullptr, 0, nullptr, nullptr, 0, &rows, &nnz), MF_OK);
    mf_repair_options o;
    ASSERT_EQ(mf_repair_options_init(&o, sizeof o), MF_OK);
    mf_repair_report r{};
    EXPECT_EQ(mf_mesh_repair(m, &o, &r), MF_ERROR_INVALID_ARGUMENT) << "report.struct_size unset";
    r.struct_size = sizeof r;
    mf_repair_options bad = o;
    bad.struct_size = 2;  // not even struct_size itself: never initialised
    EXPECT_EQ(mf_mesh_repair(m, &bad, &r), MF_ERROR_INVALID_ARGUMENT);
    bad = o;
    bad.merge_distance = std::nan("");
    EXPECT_EQ(mf_mesh_repair(m, &bad, &r), MF_ERROR_INVALID_ARGUMENT);
    ASSERT_EQ(mf_mesh_repair(m, &o, &r), MF_OK) << last();
    EXPECT_EQ(r.degenerate_triangles_removed, 1u);
    EXPECT_EQ(r.unreferenced_vertices_removed, 1u);
    EXPECT_EQ(r.triangles_out, 1u);
    EXPECT_EQ(mf_mesh_laplacian(m, MF_LAPLACIAN_COTANGENT, nullptr, 0, nullptr, nullptr, 0, &rows, &nnz), MF_OK);
    mf_mesh_destroy(m);
}

TEST(CApi, VersionedReportWritesOnlyWhatTheCallerHas) {
    mf_mesh* m = square();
    struct OldReport {
        std::uint32_t struct_size;
        std::size_t vertices_in;
    };
    struct Padded {
        OldReport old;
        std::size_t canary;
    } p{};
    p.old.struct_size = sizeof(OldReport);
    p.canary = 0xdeadbeef;
    ASSERT_EQ(mf_mesh_repair(m, nullptr, reinterpret_cast<mf_repair_report*>(&p)), MF_OK);
    EXPECT_EQ(p.old.vertices_in, 4u);
    EXPECT_EQ(p.canary, 0xdeadbeefu);
    mf_mesh_destroy(m);
}

TEST(CApi, FilesWithProblemsGiveParseOrIoErrors) {
    mf_mesh* m = nullptr;
    EXPECT_EQ(mf_mesh_load("/nonexistent/dir/face.ply", &m), MF_ERROR_IO);
    EXPECT_NE(last().find("/nonexistent/dir/face.ply"), std::string::npos) << last();
    EXPECT_EQ(mf_mesh_load("", &m), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_mesh_load(write_file("a.xyz", "1 2 3\n").c_str(), &m), MF_ERROR_UNSUPPORTED);
    EXPECT_EQ(mf_mesh_load(write_file("trunc.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 3\n"
                                                   "property float x\nproperty float y\nproperty float z\n"
                                                   "end_header\n\x01\x02").c_str(), &m),
              MF_ERROR_PARSE);
    EXPECT_NE(last().find("ends early"), std::string::npos) << last();
    EXPECT_EQ(mf_mesh_load(write_file("bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").c_str(), &m), MF_ERROR_PARSE);
    EXPECT_NE(last().find("line 4"), std::string::npos) << last();
    EXPECT_EQ(mf_mesh_load(write_file("range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n").c_str(), &m),
              MF_ERROR_INVALID_MESH);
    EXPECT_EQ(mf_mesh_load(write_file("v1.wrl", "#VRML V1.0 ascii\n").c_str(), &m), MF_ERROR_UNSUPPORTED);
    EXPECT_EQ(mf_mesh_load(write_file("junk.stl", std::string(100, '\x07')).c_str(), &m), MF_ERROR_PARSE);
    EXPECT_EQ(m, nullptr);

    mf_mesh* sq = square();
    EXPECT_EQ(mf_mesh_save(sq, "/nonexistent/dir/out.ply", 0), MF_ERROR_IO);
    EXPECT_EQ(mf_mesh_save(sq, "out.unknown", 0), MF_ERROR_UNSUPPORTED);
    EXPECT_EQ(mf_mesh_save(sq, "out.ply", 0x80), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_mesh_save(sq, "out.wrl", 0), MF_ERROR_UNSUPPORTED);
    mf_mesh_destroy(sq);

    std::size_t n = 0;
    EXPECT_EQ(mf_landmarks_load(write_file("lm.txt", "1 2\n").c_str(), nullptr, 0, &n), MF_ERROR_PARSE);
    const std::string lm = write_file("lm2.txt", "1 2 3\nnan nan nan\n");
    ASSERT_EQ(mf_landmarks_load(lm.c_str(), nullptr, 0, &n), MF_OK);
    EXPECT_EQ(n, 2u);
    double xyz[6];
    EXPECT_EQ(mf_landmarks_load(lm.c_str(), xyz, 1, &n), MF_ERROR_BUFFER_TOO_SMALL);
    ASSERT_EQ(mf_landmarks_load(lm.c_str(), xyz, 2, &n), MF_OK);
    EXPECT_EQ(xyz[2], 3.0);
    EXPECT_TRUE(std::isnan(xyz[3]));
}

TEST(CApi, CppWrapperThrowsWithStatusAndMessage) {
    try {
        morphface::Mesh::load("/nonexistent.ply");
        FAIL() << "no exception";
    } catch (const morphface::Error& e) {
        EXPECT_EQ(e.status(), MF_ERROR_IO);
        EXPECT_NE(std::string(e.what()).find("MF_ERROR_IO"), std::string::npos);
    }
    morphface::Mesh a(morphface::points_view(kSquare, 4), morphface::indices_view(kTris, 2));
    morphface::Mesh b = a;  // deep copy
    b.set_vertices(morphface::points_view(kSquare, 4));
    EXPECT_EQ(b.vertex_count(), 4u);
    morphface::Mesh c = std::move(b);
    EXPECT_FALSE(static_cast<bool>(b));
    EXPECT_EQ(c.triangle_count(), 2u);
    EXPECT_EQ(a.topology().euler_characteristic, 1);
}

// The iBUG conventions the CLI uses, through the C ABI: 51 points are 17-67.
TEST(CApi, LandmarkConventions) {
    std::vector<double> p51(3 * 51), out(3 * 68, 0.0);
    for (std::size_t i = 0; i < p51.size(); ++i) p51[i] = static_cast<double>(i);
    ASSERT_EQ(mf_landmarks_to_68(p51.data(), 51, out.data()), MF_OK);
    for (int i = 0; i < 3 * 17; ++i) EXPECT_TRUE(std::isnan(out[i])) << i;
    EXPECT_EQ(out[3 * 17], 0.0);
    EXPECT_EQ(out[3 * 68 - 1], p51.back());
    EXPECT_EQ(mf_landmarks_to_68(p51.data(), 50, out.data()), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(last().find("51"), std::string::npos) << last();
    EXPECT_EQ(mf_landmarks_to_68(nullptr, 51, out.data()), MF_ERROR_NULL_ARGUMENT);
    // Eyes 36-41 at x = 0 and 42-47 at x = 6.5: IOD 6.5; the jaw's NaNs do not matter.
    for (int i = 36; i < 48; ++i) {
        out[3 * i] = i < 42 ? 0.0 : 6.5;
        out[3 * i + 1] = out[3 * i + 2] = 1.0;
    }
    double iod = 0;
    ASSERT_EQ(mf_landmarks_inter_ocular_distance(out.data(), &iod), MF_OK);
    EXPECT_DOUBLE_EQ(iod, 6.5);
    out[3 * 40] = std::nan("");
    ASSERT_EQ(mf_landmarks_inter_ocular_distance(out.data(), &iod), MF_OK);
    EXPECT_TRUE(std::isnan(iod));
    EXPECT_EQ(mf_landmarks_inter_ocular_distance(nullptr, &iod), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_landmarks_inter_ocular_distance(out.data(), nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_landmarks_to_68(p51.data(), 51, nullptr), MF_ERROR_NULL_ARGUMENT);
}

// Every handle is move-assignable, so `r = register_scan(...)` compiles; the
// assigned-to handle frees what it held (ASan's leak check runs this file).
static_assert(std::is_nothrow_move_assignable<morphface::Mesh>::value, "Mesh");
static_assert(std::is_nothrow_move_assignable<morphface::SurfaceIndex>::value, "SurfaceIndex");
static_assert(std::is_nothrow_move_assignable<morphface::PointIndex>::value, "PointIndex");
static_assert(std::is_nothrow_move_assignable<morphface::Template>::value, "Template");
static_assert(std::is_nothrow_move_assignable<morphface::Registration>::value, "Registration");
static_assert(std::is_nothrow_move_assignable<morphface::ModelFit>::value, "ModelFit");
static_assert(std::is_nothrow_move_assignable<morphface::Model>::value, "Model");

TEST(CApi, HandlesMoveAssign) {
    morphface::Mesh square(morphface::points_view(kSquare, 4), morphface::indices_view(kTris, 2));
    morphface::SurfaceIndex a(square), b(square);
    const mf_surface_index* held = b.get();
    a = std::move(b);  // a's old index is freed, b's moves over
    EXPECT_EQ(a.get(), held);
    EXPECT_EQ(b.get(), nullptr);
    const std::vector<morphface::Point> pts = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    morphface::PointIndex p(pts), q(pts);
    p = std::move(q);
    EXPECT_EQ(q.get(), nullptr);
    EXPECT_NE(p.get(), nullptr);
    auto t = morphface::Template::default_ict();
    t = morphface::Template::default_ict();
    EXPECT_NE(t.get(), nullptr);
}

}  // namespace
