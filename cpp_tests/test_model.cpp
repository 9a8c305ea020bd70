// The morphable model through the C ABI and the C++ wrapper: the joint fit
// against Eigen solving the same regularised least squares, generation,
// building, saving and loading, reconstruction, and bad input.
#include "test_support.hpp"

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>

namespace {

const std::string kIct = support::data_dir() + "/ict-face/ict_face_only.npz";

std::string temp_path(const std::string& name) {
    return (std::filesystem::temp_directory_path() / ("morphface-" + std::to_string(::getpid()) + "-" + name)).string();
}

Eigen::VectorXd flat(const std::vector<morphface::Point>& p) {
    Eigen::VectorXd x(3 * p.size());
    for (std::size_t v = 0; v < p.size(); ++v)
        for (int c = 0; c < 3; ++c) x[3 * v + c] = p[v][c];
    return x;
}

TEST(Model, JointFitEqualsEigenOnTheSameLeastSquares) {
    const auto model = morphface::Model::import_ict(kIct, 0.5);
    const auto info = model.info();
    ASSERT_EQ(info.vertices, 9409u);
    ASSERT_EQ(info.identity_components, 100u);
    ASSERT_EQ(info.expression_components, 53u);
    // The design matrix A (columns σ_j u_j) recovered through instances alone.
    const Eigen::VectorXd mean = flat(model.instance({}).vertices());
    const std::size_t k = 30 + 20;
    Eigen::MatrixXd a(mean.size(), k);
    for (std::size_t j = 0; j < k; ++j) {
        morphface::Coefficients c;
        if (j < 30) {
            c.identity.assign(30, 0.0);
            c.identity[j] = 1.0;
        } else {
            c.expression.assign(20, 0.0);
            c.expression[j - 30] = 1.0;
        }
        a.col(j) = flat(model.instance(c).vertices()) - mean;
    }
    // A target face: a model face plus a smooth bump the model cannot follow.
    auto truth = model.random_coefficients(3);
    auto target = model.instance(truth).vertices();
    for (auto& p : target) p[2] += 0.05 * std::sin(p[0]) * std::cos(p[1]);
    std::vector<std::uint32_t> observed;
    for (std::uint32_t v = 0; v < info.vertices; v += 3) observed.push_back(v);

    mf_fit_options options;
    ASSERT_EQ(mf_fit_options_init(&options, sizeof options), MF_OK);
    options.identity_components = 30;
    options.expression_components = 20;
    options.noise_sd = 0.02;  // cm
    const auto fit = model.fit(morphface::Mesh(target, model.instance({}).triangles()), observed, &options);
    const auto c = fit.coefficients();
    ASSERT_EQ(c.identity.size(), 30u);
    ASSERT_EQ(c.expression.size(), 20u);

    // Eigen: (A_oᵀ A_o / σ² + I) α = A_oᵀ (y_o − mean_o) / σ².
    Eigen::MatrixXd ao(3 * observed.size(), k);
    Eigen::VectorXd r(3 * observed.size());
    const Eigen::VectorXd y = flat(target);
    for (std::size_t i = 0; i < observed.size(); ++i)
        for (int cc = 0; cc < 3; ++cc) {
            ao.row(3 * i + cc) = a.row(3 * observed[i] + cc);
            r[3 * i + cc] = y[3 * observed[i] + cc] - mean[3 * observed[i] + cc];
        }
    const double s2 = options.noise_sd * options.noise_sd;
    const Eigen::MatrixXd normal = ao.transpose() * ao / s2 + Eigen::MatrixXd::Identity(k, k);
    const Eigen::VectorXd alpha = normal.ldlt().solve(ao.transpose() * r / s2);
    double worst = 0;
    for (std::size_t j = 0; j < k; ++j) {
        const double ours = j < 30 ? c.identity[j] : c.expression[j - 30];
        worst = std::max(worst, std::abs(ours - alpha[j]));
    }
    std::printf("  joint fit: largest coefficient difference from Eigen %.2e (coefficients up to %.2f)\n", worst,
                alpha.cwiseAbs().maxCoeff());
    EXPECT_LT(worst, 1e-6 * std::max(1.0, alpha.cwiseAbs().maxCoeff()));

    // The posterior: per-vertex sd equals sqrt(trace(A_v Σ A_vᵀ)).
    const auto sd = fit.vertex_sd(info.vertices);
    const Eigen::MatrixXd sigma = normal.inverse();
    double worst_sd = 0;
    for (std::uint32_t v = 0; v < info.vertices; v += 401) {
        const Eigen::MatrixXd av = a.middleRows(3 * v, 3);
        const double want = std::sqrt((av * sigma * av.transpose()).trace());
        worst_sd = std::max(worst_sd, std::abs(sd[v] - want) / want);
    }
    EXPECT_LT(worst_sd, 1e-6) << "posterior sd differs from Eigen's";
    const auto s = fit.summary();
    EXPECT_NEAR(s.noise_sd, 0.02, 1e-15);
    EXPECT_EQ(s.pose[0], 1.0);
    EXPECT_EQ(s.pose[15], 1.0);
}

TEST(Model, BuildSaveLoadAndReconstruct) {
    const auto ict = morphface::Model::import_ict(kIct, 0.5);
    // Ten people from the ICT model, neutral and with two expressions.
    std::vector<morphface::Mesh> meshes;
    std::vector<std::string> ids, exprs;
    for (int person = 0; person < 10; ++person) {
        auto c = ict.random_coefficients(100 + person);
        for (int e = 0; e < 3; ++e) {
            morphface::Coefficients ce{c.identity, std::vector<double>(53, 0.0)};
            if (e > 0) ce.expression = ict.random_coefficients(1000 + 3 * person + e).expression;
            meshes.push_back(ict.instance(ce));
            ids.push_back("p" + std::to_string(person));
            exprs.push_back(e == 0 ? "neutral" : (e == 1 ? "smile" : "frown"));
        }
    }
    std::vector<const morphface::Mesh*> ptrs;
    for (auto& m : meshes) ptrs.push_back(&m);
    mf_model_build_options options;
    ASSERT_EQ(mf_model_build_options_init(&options, sizeof options), MF_OK);
    options.identity_components = 9;  // all: the training faces are in the model's span
    options.expression_components = 20;
    auto built = morphface::Model::build(ptrs, ids, exprs, &options);
    const auto info = built.info();
    EXPECT_EQ(info.identity_components, 9u);
    EXPECT_EQ(info.expression_components, 20u);
    EXPECT_EQ(info.landmarks, 0u);
    std::vector<std::uint32_t> lm = {100, 200, 300};
    built.set_landmarks(lm);
    EXPECT_EQ(built.info().landmarks, 3u);

    const auto path = temp_path("model.npz");
    built.save(path);
    const auto back = morphface::Model::load(path);
    std::filesystem::remove(path);
    const auto c = built.random_coefficients(7);
    const auto p = built.instance(c).vertices(), q = back.instance(c).vertices();
    double worst = 0;
    for (std::size_t v = 0; v < p.size(); ++v) worst = std::max(worst, support::max_abs_diff(p[v], q[v]));
    EXPECT_LT(worst, 1e-4);
    EXPECT_EQ(back.info().landmarks, 3u);

    // The same model through BFM 2017 / statismo HDF5, picked by the extension
    // (HDF5 is compiled into the library by default).
    const auto h5 = temp_path("model.h5");
    built.save(h5);
    const auto from_h5 = morphface::Model::load(h5);
    std::filesystem::remove(h5);
    EXPECT_EQ(from_h5.info().identity_components, 9u);
    EXPECT_EQ(from_h5.info().expression_components, 20u);
    EXPECT_EQ(from_h5.info().landmarks, 3u);
    const auto r = from_h5.instance(c).vertices();
    double worst_h5 = 0;
    for (std::size_t v = 0; v < p.size(); ++v) worst_h5 = std::max(worst_h5, support::max_abs_diff(p[v], r[v]));
    std::printf("  BFM 2017 .h5 through mf_model_save / mf_model_load: largest difference %.2e cm\n", worst_h5);
    EXPECT_LT(worst_h5, 1e-4);

    // Reconstruction keeps the observed side and fills the hidden one.
    const auto& face = meshes[4];
    const auto v = face.vertices();
    std::vector<std::uint32_t> observed;
    for (std::uint32_t i = 0; i < v.size(); ++i)
        if (v[i][0] > 0.0) observed.push_back(i);
    const auto rec = built.reconstruct(face, observed, 3);
    const auto out = rec.mesh().vertices();
    double hidden = 0, kept = 0;
    std::size_t nh = 0;
    for (std::uint32_t i = 0; i < v.size(); ++i) {
        const double d = std::sqrt(std::pow(out[i][0] - v[i][0], 2) + std::pow(out[i][1] - v[i][1], 2) +
                                   std::pow(out[i][2] - v[i][2], 2));
        if (v[i][0] > 0.0) kept = std::max(kept, v[i][0] > 2.0 ? d : 0.0);
        else {
            hidden += d;
            ++nh;
        }
    }
    std::printf("  reconstruction of a training face's hidden half: mean %.2e cm\n", hidden / nh);
    EXPECT_LT(hidden / nh, 0.01);
    EXPECT_LT(kept, 1e-9) << "observed vertices far from the seam are kept";
}

// A colour model from coloured meshes (mf_mesh_set_colors), built by
// mf_model_build beside the shape PCAs, fitted to half of a new person's
// vertices (mf_model_fit_colour) and drawn (mf_model_get_colour): in the
// model's span, the hidden half comes back.
TEST(Model, ColourModelFromColouredMeshes) {
    const auto ict = morphface::Model::import_ict(kIct, 0.5);
    const auto mean_face = ict.instance({}).vertices();
    const std::size_t n = mean_face.size();
    // Two colour patterns over the face (left-right and up-down), mixed per person.
    auto colour_of = [&](double a, double b) {
        std::vector<double> rgb(3 * n);
        for (std::size_t v = 0; v < n; ++v) {
            const double x = std::tanh(mean_face[v][0] / 5.0), y = std::tanh(mean_face[v][1] / 8.0);
            rgb[3 * v + 0] = 0.6 + 0.15 * a * x + 0.05 * b;
            rgb[3 * v + 1] = 0.45 + 0.1 * b * y;
            rgb[3 * v + 2] = 0.4 + 0.05 * a + 0.08 * b * x * y;
        }
        return rgb;
    };
    auto bytes = [](const std::vector<double>& rgb) {
        std::vector<std::array<std::uint8_t, 4>> c(rgb.size() / 3);
        for (std::size_t v = 0; v < c.size(); ++v)
            for (int k = 0; k < 3; ++k) c[v][k] = static_cast<std::uint8_t>(std::lround(rgb[3 * v + k] * 255.0));
        for (auto& x : c) x[3] = 255;
        return c;
    };
    std::vector<morphface::Mesh> meshes;
    std::vector<std::string> ids, exprs;
    for (int person = 0; person < 8; ++person) {
        auto c = ict.random_coefficients(200 + person);
        c.expression.assign(53, 0.0);
        meshes.push_back(ict.instance(c));
        meshes.back().set_colors(bytes(colour_of(std::sin(1.3 * person), std::cos(2.1 * person))));
        ids.push_back("p" + std::to_string(person));
        exprs.push_back("neutral");
    }
    EXPECT_EQ(meshes[0].colors().size(), n);
    std::vector<const morphface::Mesh*> ptrs;
    for (auto& m : meshes) ptrs.push_back(&m);
    const auto built = morphface::Model::build(ptrs, ids, exprs);
    const auto info = built.info();
    ASSERT_EQ(info.has_colour, 1u);
    EXPECT_EQ(info.colour_components, 7u);  // 8 faces: 7 directions
    // Instances carry the colour.
    EXPECT_EQ(built.instance({}).colors().size(), n);
    // A new person, observed on the left half only.
    const auto truth = colour_of(0.4, -0.7);
    std::vector<std::uint32_t> observed;
    for (std::uint32_t v = 0; v < n; ++v)
        if (mean_face[v][0] > 0.0) observed.push_back(v);
    double rms = -1;
    const auto beta = built.fit_colour(truth, observed, &rms);
    const auto fitted = built.colour(beta);
    const auto mean = built.colour();
    double hidden = 0, hidden_mean = 0;
    std::size_t nh = 0;
    for (std::uint32_t v = 0; v < n; ++v) {
        if (mean_face[v][0] > 0.0) continue;
        for (int k = 0; k < 3; ++k) {
            hidden += std::abs(fitted[3 * v + k] - truth[3 * v + k]);
            hidden_mean += std::abs(mean[3 * v + k] - truth[3 * v + k]);
        }
        nh += 3;
    }
    std::printf("  colour of a new person's hidden half: mean error %.4f (the mean colour %.4f), RMS residual %.4f\n",
                hidden / nh, hidden_mean / nh, rms);
    EXPECT_LT(hidden / nh, 0.01);
    EXPECT_LT(hidden / nh, 0.2 * hidden_mean / nh);
    // Bad input to the colour calls: a status and a message, nothing written.
    std::vector<double> small(9, -1.0), coefficients(info.colour_components);
    EXPECT_EQ(mf_model_get_colour(built.get(), nullptr, 0, small.data(), small.size()), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(small[0], -1.0);
    EXPECT_EQ(mf_model_get_colour(built.get(), nullptr, 0, nullptr, 0), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_model_get_colour(built.get(), nullptr, 2, small.data(), small.size()), MF_ERROR_NULL_ARGUMENT);
    const std::vector<double> too_many(info.colour_components + 1, 0.0);
    std::vector<double> rgb_out(3 * n);
    EXPECT_NE(mf_model_get_colour(built.get(), too_many.data(), too_many.size(), rgb_out.data(), rgb_out.size()), MF_OK);
    std::size_t needed = 0;
    EXPECT_EQ(mf_model_fit_colour(built.get(), truth.data(), n - 1, nullptr, 0, coefficients.data(), coefficients.size(),
                                  &needed, nullptr),
              MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()).find("vertex_count"), std::string::npos);
    EXPECT_EQ(mf_model_fit_colour(built.get(), nullptr, n, nullptr, 0, coefficients.data(), coefficients.size(), &needed,
                                  nullptr),
              MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_model_fit_colour(built.get(), truth.data(), n, nullptr, 3, coefficients.data(), coefficients.size(),
                                  &needed, nullptr),
              MF_ERROR_NULL_ARGUMENT);
    const std::uint32_t outside = static_cast<std::uint32_t>(n);
    EXPECT_NE(mf_model_fit_colour(built.get(), truth.data(), n, &outside, 1, coefficients.data(), coefficients.size(),
                                  &needed, nullptr),
              MF_OK);
    EXPECT_EQ(mf_model_fit_colour(built.get(), truth.data(), n, nullptr, 0, coefficients.data(), 2, &needed, nullptr),
              MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(needed, info.colour_components);
    auto mesh = built.instance({});
    std::vector<std::uint8_t> raw(4 * n);
    std::uint32_t has = 0;
    EXPECT_EQ(mf_mesh_get_colors(mesh.get(), raw.data(), 8, &has), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(has, 1u);
    EXPECT_EQ(mf_mesh_get_colors(nullptr, raw.data(), raw.size(), &has), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_set_colors(mesh.get(), raw.data(), n - 1), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()).find("vertices"), std::string::npos);
    EXPECT_EQ(mf_mesh_set_colors(mesh.get(), nullptr, n), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_mesh_set_colors(nullptr, raw.data(), n), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mesh.colors().size(), n) << "a refused call leaves the colours as they were";
    // Without colours, the model has none, and the colour calls say so.
    for (auto& m : meshes) m.set_colors({});
    const auto plain = morphface::Model::build(ptrs, ids, exprs);
    EXPECT_EQ(plain.info().has_colour, 0u);
    std::vector<double> rgb(3 * n);
    EXPECT_EQ(mf_model_get_colour(plain.get(), nullptr, 0, rgb.data(), rgb.size()), MF_ERROR_UNSUPPORTED);
}

TEST(Model, BadInputGetsStatusAndMessage) {
    mf_model* m = nullptr;
    EXPECT_EQ(mf_model_load(nullptr, &m), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_model_load("/nonexistent/model.npz", &m), MF_ERROR_IO);
    EXPECT_EQ(m, nullptr);
    const auto garbage = temp_path("garbage.npz");
    std::FILE* f = std::fopen(garbage.c_str(), "wb");
    std::fputs("not a zip archive", f);
    std::fclose(f);
    EXPECT_EQ(mf_model_load(garbage.c_str(), &m), MF_ERROR_PARSE);
    std::filesystem::remove(garbage);
    EXPECT_EQ(mf_model_load("/nonexistent/model.h5", &m), MF_ERROR_IO);
    const auto garbage_h5 = temp_path("garbage.h5");
    f = std::fopen(garbage_h5.c_str(), "wb");
    std::fputs("not an HDF5 file", f);
    std::fclose(f);
    EXPECT_EQ(mf_model_load(garbage_h5.c_str(), &m), MF_ERROR_PARSE);
    EXPECT_NE(std::string(mf_last_error_message()).find("garbage.h5"), std::string::npos);
    std::filesystem::remove(garbage_h5);
    EXPECT_EQ(m, nullptr);
    const auto model = morphface::Model::import_ict(kIct);
    mf_fit_options options;
    mf_fit_options_init(&options, sizeof options);
    options.struct_size = 0;
    mf_fit* fit = nullptr;
    auto mesh = model.instance({});
    EXPECT_EQ(mf_model_fit(model.get(), mesh.get(), nullptr, 0, &options, &fit), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()).find("struct_size"), std::string::npos);
    mf_fit_options_init(&options, sizeof options);
    options.identity_components = -5;
    EXPECT_EQ(mf_model_fit(model.get(), mesh.get(), nullptr, 0, &options, &fit), MF_ERROR_INVALID_ARGUMENT);
    const std::uint32_t bad[] = {1, 2, 99999};
    EXPECT_EQ(mf_model_fit(model.get(), mesh.get(), bad, 3, nullptr, &fit), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()).find("99999"), std::string::npos);
    EXPECT_EQ(mf_model_fit(model.get(), mesh.get(), nullptr, 5, nullptr, &fit), MF_ERROR_NULL_ARGUMENT);
    std::vector<double> too_many(101, 0.0);
    mf_mesh* out = nullptr;
    EXPECT_EQ(mf_model_instance(model.get(), too_many.data(), too_many.size(), nullptr, 0, &out),
              MF_ERROR_INVALID_ARGUMENT);
    auto small = morphface::Mesh::load(std::string(MORPHFACE_SOURCE_DIR) + "/data/template/ict_neutral.ply");
    EXPECT_EQ(fit, nullptr);
    double sd[3];
    EXPECT_EQ(mf_model_get_standard_deviations(model.get(), sd, 3, nullptr, 0), MF_ERROR_BUFFER_TOO_SMALL);
    const char* id[] = {"a"};
    const char* ex[] = {"smile"};
    const mf_mesh* ms[] = {small.get()};
    mf_model* built = nullptr;
    EXPECT_EQ(mf_model_build(ms, id, ex, 1, nullptr, &built), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(mf_last_error_message()).find("neutral"), std::string::npos);
    // The remaining entry points: NULLs, unset struct sizes, short buffers, bad indices.
    EXPECT_EQ(mf_model_build_options_init(nullptr, sizeof(mf_model_build_options)), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_fit_options_init(nullptr, sizeof(mf_fit_options)), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_model_import_ict(nullptr, 0.5, &m), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_model_import_ict("/nonexistent/ict.npz", 0.5, &m), MF_ERROR_IO);
    EXPECT_EQ(mf_model_import_ict(kIct.c_str(), -1.0, &m), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_model_save(model.get(), nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_model_save(nullptr, "/tmp/x.npz"), MF_ERROR_NULL_ARGUMENT);
    mf_model_info info{};
    EXPECT_EQ(mf_model_get_info(model.get(), &info), MF_ERROR_INVALID_ARGUMENT) << "struct_size unset";
    double few[2];
    EXPECT_EQ(mf_model_random_coefficients(model.get(), 1, few, 2, nullptr, 0), MF_ERROR_BUFFER_TOO_SMALL);
    auto copy = morphface::Model::import_ict(kIct);
    const std::uint32_t far_away[] = {5, 10000000};
    EXPECT_EQ(mf_model_set_landmarks(copy.get(), far_away, 2), MF_ERROR_INVALID_ARGUMENT);
    EXPECT_EQ(mf_model_set_landmarks(copy.get(), nullptr, 2), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(copy.info().landmarks, 68u) << "a refused call leaves the model as it was";
    EXPECT_EQ(mf_model_reconstruct(model.get(), mesh.get(), nullptr, 0, 3, nullptr, &fit), MF_ERROR_NULL_ARGUMENT);
    const std::uint32_t some[] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
    ASSERT_EQ(mf_model_fit(model.get(), mesh.get(), some, 10, nullptr, &fit), MF_OK);
    double one[1];
    EXPECT_EQ(mf_fit_get_coefficients(fit, one, 1, nullptr, 0, nullptr, nullptr), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(mf_fit_get_vertex_sd(fit, one, 1), MF_ERROR_BUFFER_TOO_SMALL);
    EXPECT_EQ(mf_fit_get_vertex_sd(fit, nullptr, 0), MF_OK) << "NULL: not wanted";
    mf_fit_summary summary{};
    EXPECT_EQ(mf_fit_get_summary(fit, &summary), MF_ERROR_INVALID_ARGUMENT) << "struct_size unset";
    EXPECT_EQ(mf_fit_get_mesh(fit, nullptr), MF_ERROR_NULL_ARGUMENT);
    EXPECT_EQ(mf_fit_get_mesh(nullptr, &out), MF_ERROR_NULL_ARGUMENT);
    mf_fit_destroy(fit);
    mf_model_destroy(nullptr);
    mf_fit_destroy(nullptr);
}

}  // namespace
