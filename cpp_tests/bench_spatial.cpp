// Benchmark: exact closest-point queries per second, 10,000 query points
// near a real ~95k-triangle head scan (FLAME demo), morphface on its thread
// pool next to CGAL's AABB tree (accelerated distance queries) and PCL's
// kd-tree (nearest vertex only, not exact), all measured in this run on the
// same data. Prints figures; asserts nothing about speed.
#include "reference/cgal_reference.hpp"
#include "reference/pcl_reference.hpp"
#include "test_support.hpp"

#include <chrono>
#include <cstdio>
#include <thread>

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

template <typename F> double best_of(int repeats, F&& f) {
    double best = 1e300;
    for (int i = 0; i < repeats; ++i) {
        const auto t0 = Clock::now();
        f();
        best = std::min(best, since(t0));
    }
    return best;
}

// Runs body(i) for i in [0, n) on `threads` std::threads.
template <typename F> void split(std::size_t n, unsigned threads, F&& body) {
    std::vector<std::thread> pool;
    for (unsigned t = 0; t < threads; ++t)
        pool.emplace_back([&, t] {
            for (std::size_t i = t; i < n; i += threads) body(i);
        });
    for (auto& th : pool) th.join();
}
}  // namespace

int main() {
    const std::string path = support::bundled_data_dir() + "/scans/flame-demo/scan.ply";
    const auto scan = morphface::Mesh::load(path);
    const PlainMesh plain = support::to_plain(scan);
    const auto v = scan.vertices();
    // 10,000 queries: scan vertices displaced by up to ±3 mm per axis (the scan is in metres).
    std::vector<morphface::Point> q;
    std::uint64_t s = 88172645463325252ull;
    auto rnd = [&] {
        s ^= s << 13, s ^= s >> 7, s ^= s << 17;
        return double(s % 2000001) / 1000000.0 - 1.0;
    };
    for (std::size_t i = 0; q.size() < 10000; i = (i + 4729) % v.size())
        q.push_back({v[i][0] + 0.003 * rnd(), v[i][1] + 0.003 * rnd(), v[i][2] + 0.003 * rnd()});
    const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
    std::printf("scan: %s, %zu vertices, %zu triangles; %zu queries; %u hardware threads\n", path.c_str(), v.size(),
                plain.triangles.size(), q.size(), hw);

    std::unique_ptr<morphface::SurfaceIndex> ours;
    const double ours_build = best_of(3, [&] { ours = std::make_unique<morphface::SurfaceIndex>(scan); });
    std::vector<morphface::ClosestPoint> hits;
    const double ours_q = best_of(5, [&] { hits = ours->closest(q); });

    std::unique_ptr<cgal_ref::AabbTree> cgal;
    const double cgal_build = best_of(3, [&] { cgal = std::make_unique<cgal_ref::AabbTree>(plain); });
    std::vector<cgal_ref::Closest> ref(q.size());
    const double cgal_1 = best_of(5, [&] { split(q.size(), 1, [&](std::size_t i) { ref[i] = cgal->closest(q[i]); }); });
    const double cgal_n = best_of(5, [&] { split(q.size(), hw, [&](std::size_t i) { ref[i] = cgal->closest(q[i]); }); });
    double worst = 0;
    for (std::size_t i = 0; i < q.size(); ++i) worst = std::max(worst, std::abs(hits[i].distance - ref[i].distance) / ref[i].distance);

    std::unique_ptr<pcl_ref::KdTree> pcl;
    const double pcl_build = best_of(3, [&] { pcl = std::make_unique<pcl_ref::KdTree>(v); });
    std::vector<std::pair<std::uint32_t, double>> nn(q.size());
    const double pcl_1 = best_of(5, [&] { split(q.size(), 1, [&](std::size_t i) { nn[i] = pcl->nearest(q[i]); }); });
    const double pcl_n = best_of(5, [&] { split(q.size(), hw, [&](std::size_t i) { nn[i] = pcl->nearest(q[i]); }); });

    const double n = double(q.size());
    std::printf("exact closest point on the surface:\n");
    std::printf("  morphface (parry BVH, %u threads): %8.3f Mq/s   build %.3f s\n", hw, n / ours_q / 1e6, ours_build);
    std::printf("  CGAL AABB_tree, 1 thread:          %8.3f Mq/s   build %.3f s (incl. accelerate_distance_queries)\n",
                n / cgal_1 / 1e6, cgal_build);
    std::printf("  CGAL AABB_tree, %u threads:         %8.3f Mq/s\n", hw, n / cgal_n / 1e6);
    std::printf("  ratio morphface / CGAL (same thread count): %.2fx; distances agree to %.1e relative\n",
                cgal_n / ours_q, worst);
    std::printf("nearest vertex (not exact closest point):\n");
    std::printf("  PCL KdTreeFLANN, 1 thread:         %8.3f Mq/s   build %.3f s\n", n / pcl_1 / 1e6, pcl_build);
    std::printf("  PCL KdTreeFLANN, %u threads:        %8.3f Mq/s\n", hw, n / pcl_n / 1e6);
    return worst < 1e-9 ? 0 : 1;
}
