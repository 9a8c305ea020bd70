// Concurrency through the C ABI: several threads register scans and fit the
// model at once, each with its own handles but one shared (read-only)
// template and model, and get exactly the results of a sequential run.
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <thread>

namespace {

const std::string kScan = support::bundled_data_dir() + "/scans/james/james.obj";
const std::string kLandmarks = support::bundled_data_dir() + "/scans/james/james_landmarks_ibug68.txt";
const std::string kIct = support::data_dir() + "/ict-face/ict_face_only.npz";

std::vector<morphface::Point> fit_face(const morphface::Model& model, std::uint64_t seed) {
    const auto c = model.random_coefficients(seed);
    const auto face = model.instance(c);
    std::vector<std::uint32_t> observed;
    for (std::uint32_t v = seed % 3; v < model.info().vertices; v += 3) observed.push_back(v);
    return model.fit(face, observed).mesh().vertices();
}

TEST(Threads, SharedTemplateAndModelGiveTheSequentialResults) {
    const auto templ = morphface::Template::default_ict();
    const auto model = morphface::Model::import_ict(kIct);
    auto scan = morphface::Mesh::load(kScan);
    scan.repair();
    const auto lm = morphface::load_landmarks(kLandmarks);
    // Sequential references.
    const auto reg_ref = morphface::register_scan(templ, scan, lm).mesh().vertices();
    std::vector<std::vector<morphface::Point>> fit_ref;
    for (std::uint64_t s = 0; s < 4; ++s) fit_ref.push_back(fit_face(model, s));
    // Four threads at once: two register, two fit, all sharing templ and model.
    std::vector<std::vector<morphface::Point>> reg_out(2), fit_out(4);
    std::vector<std::string> errors(4);
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t) {
        threads.emplace_back([&, t] {
            try {
                if (t < 2) {
                    morphface::Mesh own(scan);  // each thread its own scan handle
                    reg_out[t] = morphface::register_scan(templ, own, lm).mesh().vertices();
                }
                for (std::uint64_t s = t; s < 4; s += 2) fit_out[s] = fit_face(model, s);
            } catch (const std::exception& e) {
                errors[t] = e.what();
            }
        });
    }
    for (auto& th : threads) th.join();
    for (const auto& e : errors) EXPECT_TRUE(e.empty()) << e;
    for (const auto& r : reg_out) {
        ASSERT_EQ(r.size(), reg_ref.size());
        double worst = 0;
        for (std::size_t i = 0; i < r.size(); ++i) worst = std::max(worst, support::max_abs_diff(r[i], reg_ref[i]));
        EXPECT_EQ(worst, 0.0) << "a concurrent registration differs from the sequential one";
    }
    for (std::size_t s = 0; s < 4; ++s) {
        ASSERT_EQ(fit_out[s].size(), fit_ref[s].size());
        double worst = 0;
        for (std::size_t i = 0; i < fit_out[s].size(); ++i)
            worst = std::max(worst, support::max_abs_diff(fit_out[s][i], fit_ref[s][i]));
        EXPECT_EQ(worst, 0.0) << "a concurrent fit differs from the sequential one (seed " << s << ")";
    }
    // Errors are per thread: a failing call on one thread leaves another's message alone.
    mf_mesh* m = nullptr;
    std::string other;
    std::thread([&] {
        mf_mesh_load("/nonexistent-a.ply", &m);
        other = mf_last_error_message();
    }).join();
    EXPECT_EQ(mf_mesh_load(nullptr, &m), MF_ERROR_NULL_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()), other);
    EXPECT_NE(other.find("nonexistent-a"), std::string::npos) << other;
}

}  // namespace
