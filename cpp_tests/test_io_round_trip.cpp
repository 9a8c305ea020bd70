// Mesh I/O against OpenMesh: what OpenMesh reads from our PLY/OBJ/OFF/STL
// equals what we wrote, and what we read from OpenMesh's files equals what
// it wrote, on the real meshes.
#include "reference/openmesh_reference.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <map>

namespace fs = std::filesystem;

namespace {

struct Case {
    std::string ext;
    std::uint32_t flags;  // our save flags
    bool om_binary;       // OpenMesh's write option
};

const std::vector<Case> kCases = {
    {"ply", 0, true}, {"ply", MF_SAVE_ASCII, false}, {"obj", 0, false},
    {"off", 0, false}, {"stl", 0, true},             {"stl", MF_SAVE_ASCII, false},
};

// OpenMesh's readers and writers go through single precision: comparisons
// with what OpenMesh read or wrote are exact only to float rounding.
constexpr double kFloat = 1.0 / (1 << 23);

bool float_representable(const PlainMesh& m) {
    for (const auto& v : m.vertices)
        for (double x : v)
            if (static_cast<double>(static_cast<float>(x)) != x) return false;
    return true;
}

fs::path temp_dir() {
    fs::path d = fs::temp_directory_path() / ("morphface-io-" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
}

// STL has no shared vertices: compare triangle corners, not vertex arrays.
void expect_same_geometry(const PlainMesh& a, const PlainMesh& b, bool soup, double tol, const std::string& what) {
    ASSERT_EQ(a.triangles.size(), b.triangles.size()) << what;
    if (!soup) {
        ASSERT_EQ(a.vertices.size(), b.vertices.size()) << what;
        ASSERT_EQ(a.triangles, b.triangles) << what;
    }
    for (std::size_t t = 0; t < a.triangles.size(); ++t)
        for (int k = 0; k < 3; ++k) {
            const auto& p = a.vertices[a.triangles[t][k]];
            const auto& q = b.vertices[b.triangles[t][k]];
            for (int c = 0; c < 3; ++c)
                ASSERT_LE(std::abs(p[c] - q[c]), tol * (1 + std::abs(q[c]))) << what << " triangle " << t;
        }
}

class RoundTrip : public ::testing::TestWithParam<support::RealMesh> {};

TEST_P(RoundTrip, OpenMeshReadsWhatWeWrite) {
    auto mesh = support::load_repaired(GetParam().path);
    // Geometry only: attributes are not part of this comparison.
    morphface::Mesh bare(mesh.vertices(), mesh.triangles());
    const PlainMesh ours = support::to_plain(bare);
    const fs::path dir = temp_dir();
    for (const auto& c : kCases) {
        const std::string path = (dir / (GetParam().name + "." + c.ext)).string();
        bare.save(path, c.flags);
        PlainMesh theirs;
        ASSERT_TRUE(om_ref::read(path, theirs)) << path;
        // Exact where the coordinates are floats already (the template and
        // the PLY scans), else to OpenMesh's single precision.
        const double tol = float_representable(ours) ? 0.0 : kFloat;
        expect_same_geometry(theirs, ours, c.ext == "stl", tol, path);
    }
    fs::remove_all(dir);
}

TEST_P(RoundTrip, WeReadWhatOpenMeshWrites) {
    auto mesh = support::load_repaired(GetParam().path);
    const PlainMesh ours = support::to_plain(mesh);
    const fs::path dir = temp_dir();
    for (const auto& c : kCases) {
        const std::string path = (dir / ("om-" + GetParam().name + "." + c.ext)).string();
        ASSERT_TRUE(om_ref::write(path, ours, c.om_binary)) << path;
        PlainMesh theirs;
        ASSERT_TRUE(om_ref::read(path, theirs)) << path;
        const PlainMesh back = support::to_plain(morphface::Mesh::load(path));
        // Both libraries read the same file to the same mesh, vertex order
        // included, and that mesh is the one OpenMesh wrote. (An STL soup of a
        // mesh with coincident vertices welds differently: OpenMesh duplicates
        // vertices it cannot attach, so STL compares triangle corners.)
        const bool soup = c.ext == "stl";
        expect_same_geometry(back, theirs, soup, kFloat, path + " vs OpenMesh's own reading");
        expect_same_geometry(back, ours, soup, kFloat, path);
    }
    fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Real, RoundTrip, ::testing::ValuesIn(support::real_meshes()),
                         [](const auto& info) {
                             std::string n = info.param.name;
                             std::replace(n.begin(), n.end(), '-', '_');
                             return n;
                         });

}  // namespace
