// Registration through the C ABI: the same mesh as the Rust path (the
// morphface program), progress and cancellation, and bad input.
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

namespace {

const std::string kScan = support::bundled_data_dir() + "/scans/james/james.obj";
const std::string kLandmarks = support::bundled_data_dir() + "/scans/james/james_landmarks_ibug68.txt";

TEST(Register, CApiGivesTheSameMeshAsTheRustPath) {
    const auto templ = morphface::Template::default_ict();
    auto scan = morphface::Mesh::load(kScan);
    scan.repair();  // as `morphface register` does
    const auto lm = morphface::load_landmarks(kLandmarks);
    const auto r = morphface::register_scan(templ, scan, lm);
    const auto ours = r.mesh().vertices();
    const auto m = r.metrics();
    std::printf("  C API: %zu corresponded, feature-point error %.2f %% IOD, point-to-surface %.2f %% IOD, %.2f s\n",
                m.corresponded, m.feature_point_error_percent_iod, m.point_to_surface_percent_iod, m.seconds_total);
    EXPECT_GT(m.corresponded, ours.size() / 2);
    EXPECT_LT(m.point_to_surface_percent_iod, 2.0);

    const auto out = (std::filesystem::temp_directory_path() / ("morphface-reg-" + std::to_string(::getpid()) + ".ply")).string();
    const std::string cmd = std::string(MORPHFACE_CLI) + " register --scan '" + kScan + "' --scan-landmarks '" + kLandmarks +
                            "' --out '" + out + "' 2>/dev/null";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    const auto rust = morphface::Mesh::load(out).vertices();
    std::filesystem::remove(out);
    ASSERT_EQ(rust.size(), ours.size());
    double worst = 0;
    for (std::size_t i = 0; i < ours.size(); ++i) worst = std::max(worst, support::max_abs_diff(ours[i], rust[i]));
    EXPECT_EQ(worst, 0.0) << "deterministic: the same mesh to the bit";

    // Per-vertex outputs: v_corresp flags and distances, sized by the template.
    std::vector<std::uint8_t> flags(ours.size());
    std::vector<double> dist(ours.size());
    mf_registration* raw = nullptr;
    ASSERT_EQ(mf_register(templ.get(), scan.get(), morphface::points_view(lm), nullptr, &raw), MF_OK);
    EXPECT_EQ(mf_registration_get_vertices(raw, flags.data(), dist.data(), flags.size() - 1), MF_ERROR_BUFFER_TOO_SMALL);
    ASSERT_EQ(mf_registration_get_vertices(raw, flags.data(), dist.data(), flags.size()), MF_OK);
    std::size_t count = 0;
    for (std::size_t i = 0; i < flags.size(); ++i) {
        count += flags[i];
        ASSERT_TRUE(dist[i] >= 0.0);
    }
    EXPECT_EQ(count, m.corresponded);
    EXPECT_EQ(mf_registration_get_vertices(raw, nullptr, nullptr, flags.size()), MF_OK) << "both outputs optional";
    mf_registration_metrics small{};
    small.struct_size = 2;  // unset: not even struct_size itself
    EXPECT_EQ(mf_registration_get_metrics(raw, &small), MF_ERROR_INVALID_ARGUMENT);
    small.struct_size = 4;  // a caller that knows no field yet gets none
    EXPECT_EQ(mf_registration_get_metrics(raw, &small), MF_OK);
    EXPECT_EQ(small.iod, 0.0);
    small.struct_size = sizeof small;  // given landmarks: no detection
    ASSERT_EQ(mf_registration_get_metrics(raw, &small), MF_OK);
    EXPECT_EQ(small.landmarks_detected, 0);
    EXPECT_EQ(small.detection_uncertain, 0);
    EXPECT_TRUE(std::isnan(small.detection_score) && std::isnan(small.detection_face_coverage));
    mf_mesh* tm = nullptr;
    std::size_t nl = 0;
    ASSERT_EQ(mf_template_get_mesh(templ.get(), &tm, &nl), MF_OK);
    EXPECT_EQ(nl, 68u);
    std::size_t tv = 0;
    ASSERT_EQ(mf_mesh_get_counts(tm, &tv, nullptr), MF_OK);
    EXPECT_EQ(tv, ours.size());
    mf_mesh_destroy(tm);
    mf_registration_destroy(raw);
}

// The prior a registration starts from: a template made from the ICT mesh gets
// the built-in prior (the same result as the built-in template), a model
// passed in the options replaces it, and a model of another topology is refused.
TEST(Register, PriorFollowsTheTemplateOrTheOptions) {
    const std::string dir = std::string(MORPHFACE_SOURCE_DIR) + "/data/template/";
    const auto builtin = morphface::Template::default_ict();
    const auto ict_mesh = morphface::Mesh::load(dir + "ict_neutral.ply");
    std::vector<std::uint32_t> lmv;
    {
        std::ifstream in(dir + "ict_neutral_landmarks.txt");
        for (std::uint32_t v; in >> v;) lmv.push_back(v);
    }
    ASSERT_EQ(lmv.size(), 68u);
    const morphface::Template from_file(ict_mesh, lmv);
    auto scan = morphface::Mesh::load(kScan);
    scan.repair();
    const auto lm = morphface::load_landmarks(kLandmarks);
    const auto a = morphface::register_scan(builtin, scan, lm).mesh().vertices();
    const auto b = morphface::register_scan(from_file, scan, lm).mesh().vertices();
    ASSERT_EQ(a.size(), b.size());
    double worst = 0;
    for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, support::max_abs_diff(a[i], b[i]));
    EXPECT_EQ(worst, 0.0) << "the ICT mesh as a template gets the built-in prior";

    mf_registration_options o;
    ASSERT_EQ(mf_registration_options_init(&o, sizeof o), MF_OK);
    o.use_prior = 0;
    const auto plain = morphface::register_scan(builtin, scan, lm, &o).mesh().vertices();
    double moved = 0;
    for (std::size_t i = 0; i < a.size(); ++i) moved = std::max(moved, support::max_abs_diff(a[i], plain[i]));
    EXPECT_GT(moved, 0.0) << "use_prior = 0 is the plain method";

    // A model of another topology (one triangle) is refused by name.
    const morphface::Mesh t1(std::vector<morphface::Point>{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}},
                             std::vector<morphface::Triangle>{{0, 1, 2}});
    const morphface::Mesh t2(std::vector<morphface::Point>{{0, 0, 0}, {1.1, 0, 0}, {0, 0.9, 0}},
                             std::vector<morphface::Triangle>{{0, 1, 2}});
    const mf_mesh* meshes[] = {t1.get(), t2.get()};
    const char* identities[] = {"p", "q"};
    const char* expressions[] = {"neutral", "neutral"};
    mf_model* tiny = nullptr;
    ASSERT_EQ(mf_model_build(meshes, identities, expressions, 2, nullptr, &tiny), MF_OK) << mf_last_error_message();
    o.use_prior = 1;
    o.prior_model = tiny;
    mf_registration* r = nullptr;
    EXPECT_EQ(mf_register(builtin.get(), scan.get(), morphface::points_view(lm), &o, &r), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()).find("prior_model"), std::string::npos) << mf_last_error_message();
    EXPECT_EQ(r, nullptr);
    mf_model_destroy(tiny);
}

extern "C" int cancel_after(void* user, double fraction) {
    auto* calls = static_cast<int*>(user);
    ++*calls;
    return fraction > 0.3 ? 1 : 0;
}

TEST(Register, ProgressAndCancellation) {
    const auto templ = morphface::Template::default_ict();
    auto scan = morphface::Mesh::load(kScan);
    const auto lm = morphface::load_landmarks(kLandmarks);
    mf_registration_options o;
    ASSERT_EQ(mf_registration_options_init(&o, sizeof o), MF_OK);
    int calls = 0;
    o.progress = cancel_after;
    o.user_data = &calls;
    mf_registration* r = nullptr;
    EXPECT_EQ(mf_register(templ.get(), scan.get(), morphface::points_view(lm), &o, &r), MF_ERROR_CANCELLED);
    EXPECT_EQ(r, nullptr);
    EXPECT_GT(calls, 1);
}

TEST(Register, WithoutLandmarks) {
    const auto templ = morphface::Template::default_ict();
    auto scan = morphface::Mesh::load(kScan);
    scan.repair();  // as `morphface register` does
    const auto lm = morphface::load_landmarks(kLandmarks);
    std::vector<double> found(3 * lm.size()), confidence(lm.size());
    ASSERT_EQ(mf_detect_landmarks(templ.get(), scan.get(), found.data(), confidence.data(), lm.size()), MF_OK);
    // Against the annotation, where both have the point, in IODs.
    const auto dist = [](const double* a, const morphface::Point& b) {
        return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
    };
    const double eye[3] = {lm[36][0], lm[36][1], lm[36][2]};
    const double iod = dist(eye, lm[45]);
    double sum = 0;
    int n = 0;
    for (std::size_t i = 0; i < lm.size(); ++i) {
        const double d = dist(&found[3 * i], lm[i]);
        if (std::isfinite(d)) {
            sum += d;
            ++n;
        }
        EXPECT_TRUE(confidence[i] >= 0.0 && confidence[i] <= 1.0);
    }
    std::printf("  detected landmarks: %d shown, %.2f %% IOD from the annotation\n", n, 100.0 * sum / n / iod);
    EXPECT_GT(n, 40);
    EXPECT_LT(sum / n, 0.1 * iod);
    // Too short an array is refused before the search, and nothing is written.
    found[0] = -7.0;
    EXPECT_EQ(mf_detect_landmarks(templ.get(), scan.get(), found.data(), nullptr, lm.size() - 1),
              MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(found[0], -7.0);
    EXPECT_EQ(mf_detect_landmarks(nullptr, scan.get(), found.data(), nullptr, lm.size()), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_detect_landmarks(templ.get(), nullptr, found.data(), nullptr, lm.size()), MF_ERROR_NULL_ARGUMENT);

    // An empty landmark view registers from the detected landmarks, exactly as
    // `morphface register` without --scan-landmarks does.
    mf_points_view none{};
    mf_registration* raw = nullptr;
    ASSERT_EQ(mf_register(templ.get(), scan.get(), none, nullptr, &raw), MF_OK);
    // The metrics say the landmarks were detected, and how surely.
    mf_registration_metrics m{};
    m.struct_size = sizeof m;
    ASSERT_EQ(mf_registration_get_metrics(raw, &m), MF_OK);
    EXPECT_EQ(m.landmarks_detected, 1);
    EXPECT_EQ(m.detection_uncertain, 0) << "a whole face, seen from the front";
    EXPECT_GT(m.detection_face_coverage, 0.8);
    EXPECT_LE(m.detection_face_coverage, 1.0);
    EXPECT_GT(m.detection_score, m.detection_runner_up_score);
    mf_mesh* result = nullptr;
    ASSERT_EQ(mf_registration_get_mesh(raw, &result), MF_OK);
    const morphface::Mesh ours(result);
    mf_registration_destroy(raw);
    const auto out = (std::filesystem::temp_directory_path() / ("morphface-free-" + std::to_string(::getpid()) + ".ply")).string();
    const std::string cmd = std::string(MORPHFACE_CLI) + " register --scan '" + kScan + "' --out '" + out + "' 2>/dev/null";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    const auto rust = morphface::Mesh::load(out).vertices();
    std::filesystem::remove(out);
    const auto mine = ours.vertices();
    ASSERT_EQ(rust.size(), mine.size());
    double worst = 0;
    for (std::size_t i = 0; i < mine.size(); ++i) worst = std::max(worst, support::max_abs_diff(mine[i], rust[i]));
    EXPECT_EQ(worst, 0.0) << "deterministic: the same mesh to the bit";
}

TEST(Register, BadInput) {
    const auto templ = morphface::Template::default_ict();
    auto scan = morphface::Mesh::load(kScan);
    auto lm = morphface::load_landmarks(kLandmarks);
    mf_registration* r = nullptr;
    EXPECT_EQ(mf_register(nullptr, scan.get(), morphface::points_view(lm), nullptr, &r), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_register(templ.get(), nullptr, morphface::points_view(lm), nullptr, &r), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_register(templ.get(), scan.get(), morphface::points_view(lm), nullptr, nullptr), MF_ERROR_NULL_ARGUMENT);
    std::vector<morphface::Point> few(lm.begin(), lm.begin() + 10);
    EXPECT_EQ(mf_register(templ.get(), scan.get(), morphface::points_view(few), nullptr, &r), MF_ERROR_INVALID_ARGUMENT);
    std::vector<morphface::Point> nan(68, {NAN, NAN, NAN});
    EXPECT_EQ(mf_register(templ.get(), scan.get(), morphface::points_view(nan), nullptr, &r), MF_ERROR_DEGENERATE);
    // The scan moved far away from its landmarks: nothing corresponds.
    auto v = scan.vertices();
    for (auto& p : v) p[0] += 1e5;
    auto far = scan;
    far.set_vertices(morphface::points_view(v));
    EXPECT_EQ(mf_register(templ.get(), far.get(), morphface::points_view(lm), nullptr, &r), MF_ERROR_NO_OVERLAP);
    mf_registration_options o;
    ASSERT_EQ(mf_registration_options_init(&o, sizeof o), MF_OK);
    o.stiffness_first = 300.0;  // a first stiffness without the last one and the stages
    EXPECT_EQ(mf_register(templ.get(), scan.get(), morphface::points_view(lm), &o, &r), MF_ERROR_INVALID_ARGUMENT);
    o = mf_registration_options{};
    EXPECT_EQ(mf_register(templ.get(), scan.get(), morphface::points_view(lm), &o, &r), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(r, nullptr);
    mf_template* t = nullptr;
    const std::uint32_t bad_lm[] = {0, 999999};
    EXPECT_EQ(mf_template_create(scan.get(), bad_lm, 2, &t), MF_ERROR_INVALID_MESH);
    EXPECT_EQ(mf_template_create(nullptr, bad_lm, 2, &t), MF_ERROR_NULL_ARGUMENT);
    mf_template_destroy(nullptr);
    mf_registration_destroy(nullptr);
    mf_registration_metrics m{};
    EXPECT_EQ(mf_registration_get_metrics(nullptr, &m), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_registration_get_vertices(nullptr, nullptr, nullptr, 0), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_registration_get_mesh(nullptr, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_template_get_mesh(nullptr, nullptr, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_registration_options_init(nullptr, sizeof(mf_registration_options)), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_template_create_default(nullptr), MF_ERROR_NULL_ARGUMENT);
}

}  // namespace
