// Benchmark: load time of a 1-million-triangle binary PLY with morphface and
// with OpenMesh, measured on the same file in the same run, and morphface's
// Laplacian assembly time. Prints figures; asserts nothing about speed.
//
//   bench_mesh [subdivisions=3] [repeats=5]
#include "reference/openmesh_reference.hpp"

#include <morphface.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <unordered_map>

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

template <typename F> double median_time(int repeats, F&& f) {
    std::vector<double> t;
    for (int i = 0; i < repeats; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        f();
        t.push_back(seconds_since(t0));
    }
    std::sort(t.begin(), t.end());
    return t[t.size() / 2];
}

// Midpoint subdivision: every triangle into four.
void subdivide(std::vector<morphface::Point>& v, std::vector<morphface::Triangle>& f) {
    std::unordered_map<std::uint64_t, std::uint32_t> mid;
    auto midpoint = [&](std::uint32_t a, std::uint32_t b) {
        const std::uint64_t key = (std::uint64_t(std::min(a, b)) << 32) | std::max(a, b);
        auto it = mid.find(key);
        if (it != mid.end()) return it->second;
        v.push_back({(v[a][0] + v[b][0]) / 2, (v[a][1] + v[b][1]) / 2, (v[a][2] + v[b][2]) / 2});
        const auto id = static_cast<std::uint32_t>(v.size() - 1);
        mid.emplace(key, id);
        return id;
    };
    std::vector<morphface::Triangle> out;
    out.reserve(f.size() * 4);
    for (const auto& t : f) {
        const auto ab = midpoint(t[0], t[1]), bc = midpoint(t[1], t[2]), ca = midpoint(t[2], t[0]);
        out.push_back({t[0], ab, ca});
        out.push_back({ab, t[1], bc});
        out.push_back({ca, bc, t[2]});
        out.push_back({ab, bc, ca});
    }
    f.swap(out);
}

}  // namespace

int main(int argc, char** argv) {
    const int levels = argc > 1 ? std::atoi(argv[1]) : 3;
    const int repeats = argc > 2 ? std::atoi(argv[2]) : 5;
    const auto base = morphface::Mesh::load(std::string(MORPHFACE_SOURCE_DIR) + "/data/template/ict_neutral.ply");
    auto v = base.vertices();
    auto f = base.triangles();
    for (int i = 0; i < levels; ++i) subdivide(v, f);
    const morphface::Mesh big(v, f);
    const auto path = (std::filesystem::temp_directory_path() / "morphface-bench-1m.ply").string();
    big.save(path, MF_SAVE_FLOAT32);
    const auto bytes = std::filesystem::file_size(path);
    std::printf("mesh: ICT template subdivided %d times: %zu vertices, %zu triangles, binary PLY (float) %.1f MB\n",
                levels, big.vertex_count(), big.triangle_count(), bytes / 1e6);

    const double ours = median_time(repeats, [&] { morphface::Mesh::load(path); });
    PlainMesh om;
    const double theirs = median_time(repeats, [&] { om_ref::read(path, om); });
    if (om.triangles.size() != big.triangle_count()) {
        std::fprintf(stderr, "OpenMesh read %zu triangles, expected %zu\n", om.triangles.size(), big.triangle_count());
        return 1;
    }
    std::printf("load binary PLY:      morphface %.3f s   OpenMesh %.3f s   ratio OpenMesh/morphface %.2fx\n", ours,
                theirs, theirs / ours);
    for (auto kind : {MF_LAPLACIAN_UNIFORM, MF_LAPLACIAN_COTANGENT}) {
        std::size_t rows = 0, nnz = 0;
        const double assembly = median_time(repeats, [&] {
            morphface::check(mf_mesh_laplacian(big.get(), kind, nullptr, 0, nullptr, nullptr, 0, &rows, &nnz));
        });
        const double full = median_time(repeats, [&] { big.laplacian(kind); });
        std::printf("%-10s Laplacian: assembly %.3f s (%zu nonzeros); size query + copy-out through the C API %.3f s\n",
                    kind == MF_LAPLACIAN_UNIFORM ? "uniform" : "cotangent", assembly, nnz, full);
    }
    std::filesystem::remove(path);
    return 0;
}
