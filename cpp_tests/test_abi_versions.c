/* Versioned structures across versions, in plain C: every options and
 * report structure of the header, as an older caller would declare it
 * (truncated after its first field: "version 0") and as a newer one would
 * (padded with fields this library does not know: "future").
 *
 * - *_init writes exactly the caller's size: defaults in the prefix, zeros
 *   in the unknown tail, nothing past it.
 * - A truncated options structure reads as its prefix plus the library's
 *   defaults, whatever lies in memory after it; a padded one is accepted
 *   when its unknown fields are zero, refused when one is set.
 * - A report gets what fits its struct_size: a truncated one is written
 *   no further, a padded one has its unknown fields zeroed.
 * Exit status 0 when every check holds. */
#include <morphface.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

static int failures = 0;
#define CHECK(cond)                                                                        \
    do {                                                                                   \
        if (!(cond)) {                                                                     \
            fprintf(stderr, "%s:%d: %s failed (%s)\n", __FILE__, __LINE__, #cond,          \
                    mf_last_error_message());                                              \
            failures++;                                                                    \
        }                                                                                  \
    } while (0)

/* Bytes up to the end of `field`: an older header's structure. */
#define PREFIX(T, field) ((uint32_t)(offsetof(T, field) + sizeof(((T *)0)->field)))
#define FUTURE_BYTES 64
#define GARBAGE 0xAB

/* *_init: prefix, future and bad sizes. */
#define CHECK_INIT(T, init, first)                                                         \
    do {                                                                                   \
        union { T t; unsigned char b[sizeof(T) + FUTURE_BYTES]; } u;                       \
        T full;                                                                            \
        size_t k;                                                                          \
        const uint32_t small = PREFIX(T, first);                                           \
        CHECK(init(&full, sizeof full) == MF_OK && full.struct_size == sizeof full);       \
        memset(&u, GARBAGE, sizeof u);                                                     \
        CHECK(init(&u.t, small) == MF_OK && u.t.struct_size == small);                     \
        CHECK(memcmp(&u.t.first, &full.first, sizeof full.first) == 0);                    \
        for (k = small; k < sizeof u; k++) CHECK(u.b[k] == GARBAGE);                       \
        memset(&u, GARBAGE, sizeof u);                                                     \
        CHECK(init(&u.t, sizeof u) == MF_OK && u.t.struct_size == sizeof u);               \
        for (k = sizeof(T); k < sizeof u; k++) CHECK(u.b[k] == 0);                         \
        CHECK(init(&u.t, 2) == MF_ERROR_INVALID_ARGUMENT);                                 \
        CHECK(init(NULL, sizeof(T)) == MF_ERROR_NULL_ARGUMENT);                            \
    } while (0)

/* An options structure read by CALL (which uses `o`). */
#define CHECK_OPTIONS(T, init, first, CALL)                                                \
    do {                                                                                   \
        union { T t; unsigned char b[sizeof(T) + FUTURE_BYTES]; } u;                       \
        const T *o = &u.t;                                                                 \
        memset(&u, GARBAGE, sizeof u);                                                     \
        init(&u.t, PREFIX(T, first));                                                      \
        CHECK((CALL) == MF_OK);                                                            \
        init(&u.t, sizeof u);                                                              \
        CHECK((CALL) == MF_OK);                                                            \
        u.b[sizeof(T) + 8] = 1;                                                            \
        CHECK((CALL) == MF_ERROR_INVALID_ARGUMENT);                                        \
        CHECK(strstr(mf_last_error_message(), #T) != NULL);                                \
        u.t.struct_size = 0;                                                               \
        CHECK((CALL) == MF_ERROR_INVALID_ARGUMENT);                                        \
    } while (0)

/* A report written by CALL (which uses `r`). */
#define CHECK_REPORT(T, first, CALL)                                                       \
    do {                                                                                   \
        union { T t; unsigned char b[sizeof(T) + FUTURE_BYTES]; } u;                       \
        T full;                                                                            \
        T *r = &full;                                                                      \
        size_t k;                                                                          \
        const uint32_t small = PREFIX(T, first);                                           \
        memset(&full, 0, sizeof full);                                                     \
        full.struct_size = sizeof full;                                                    \
        CHECK((CALL) == MF_OK && full.struct_size == sizeof full);                         \
        r = &u.t;                                                                          \
        memset(&u, GARBAGE, sizeof u);                                                     \
        u.t.struct_size = small;                                                           \
        CHECK((CALL) == MF_OK && u.t.struct_size == small);                                \
        CHECK(memcmp(&u.t.first, &full.first, sizeof full.first) == 0);                   \
        for (k = small; k < sizeof u; k++) CHECK(u.b[k] == GARBAGE);                       \
        memset(&u, GARBAGE, sizeof u);                                                     \
        u.t.struct_size = sizeof u;                                                        \
        CHECK((CALL) == MF_OK && u.t.struct_size == sizeof u);                             \
        CHECK(memcmp(&u.t.first, &full.first, sizeof full.first) == 0);                   \
        for (k = sizeof(T); k < sizeof u; k++) CHECK(u.b[k] == 0);                         \
        u.t.struct_size = 0;                                                               \
        CHECK((CALL) == MF_ERROR_INVALID_ARGUMENT);                                        \
    } while (0)

static mf_mesh *tetrahedron(double stretch) {
    const double p[] = {0, 0, 0, stretch, 0, 0, 0, 1, 0, 0, 0, 1 + 0.5 * stretch};
    const uint32_t t[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    mf_points_view v = {p, 4, 24, 8, MF_SCALAR_FLOAT64};
    mf_indices_view f = {t, 4, 12, 4, MF_INDEX_UINT32};
    mf_mesh *m = NULL;
    CHECK(mf_mesh_create(v, f, &m) == MF_OK);
    return m;
}

/* Consumers that free what they make, so that repeated calls leak nothing. */
static mf_status build_and_free(mf_mesh *const *people, const char **ids, const char **exprs, const mf_model_build_options *o) {
    mf_model *m = NULL;
    mf_status s = mf_model_build((const mf_mesh *const *)people, ids, exprs, 3, o, &m);
    mf_model_destroy(m);
    return s;
}

static mf_status fit_and_free(const mf_model *model, const mf_mesh *mesh, const mf_fit_options *o) {
    mf_fit *f = NULL;
    mf_status s = mf_model_fit(model, mesh, NULL, 0, o, &f);
    mf_fit_destroy(f);
    return s;
}

static mf_status register_and_free(const mf_template *t, const mf_mesh *scan, mf_points_view l,
                              const mf_registration_options *o) {
    mf_registration *r = NULL;
    mf_status s = mf_register(t, scan, l, o, &r);
    mf_registration_destroy(r);
    return s;
}

int main(void) {
    /* The built-in template's face: the surface of the spatial calls, its
     * landmarks their queries (and the registration's scan landmarks). */
    mf_template *templ = NULL;
    mf_mesh *face = NULL, *mesh = tetrahedron(1.0);
    mf_surface_index *index = NULL;
    size_t lm[68], n = 0, v = 0, k;
    static double pos[3 * 20000], landmarks[3 * 68], closest[3 * 68], distances[68];
    mf_points_view queries = {landmarks, 68, 24, 8, MF_SCALAR_FLOAT64};
    mf_similarity sim;
    CHECK(mf_template_create_default(&templ) == MF_OK);
    CHECK(mf_template_get_mesh(templ, &face, &n) == MF_OK && n == 68);
    {
        FILE *f = fopen(MORPHFACE_SOURCE_DIR "/data/template/ict_neutral_landmarks.txt", "r");
        CHECK(f != NULL);
        for (k = 0; f && k < 68; k++) CHECK(fscanf(f, "%zu", &lm[k]) == 1);
        if (f) fclose(f);
    }
    CHECK(mf_mesh_get_counts(face, &v, &n) == MF_OK && v <= 20000);
    for (k = 0; k < 68; k++) CHECK(lm[k] < v);
    if (failures) return 1;
    CHECK(mf_mesh_get_vertices(face, (mf_points_buffer){pos, v, 24, 8, MF_SCALAR_FLOAT64}) == MF_OK);
    for (k = 0; k < 68; k++) memcpy(&landmarks[3 * k], &pos[3 * lm[k]], 3 * sizeof(double));
    CHECK(mf_surface_index_create(face, &index) == MF_OK);

    /* Options: init, and read by their consumer. */
    CHECK_INIT(mf_repair_options, mf_repair_options_init, merge_distance);
    CHECK_INIT(mf_correspondence_rules, mf_correspondence_rules_init, reject_boundary);
    CHECK_INIT(mf_icp_options, mf_icp_options_init, metric);
    CHECK_INIT(mf_model_build_options, mf_model_build_options_init, identity_components);
    CHECK_INIT(mf_fit_options, mf_fit_options_init, identity_components);
    CHECK_INIT(mf_registration_options, mf_registration_options_init, use_prior);

    CHECK_OPTIONS(mf_repair_options, mf_repair_options_init, merge_distance, mf_mesh_repair(mesh, o, NULL));
    CHECK_OPTIONS(mf_icp_options, mf_icp_options_init, metric, mf_icp(queries, index, o, NULL, &sim, NULL));
    CHECK_OPTIONS(mf_correspondence_rules, mf_correspondence_rules_init, reject_boundary,
                  mf_find_correspondences(face, index, o, (mf_points_buffer){NULL, 0, 0, 0, MF_SCALAR_FLOAT64},
                                          NULL, NULL, NULL));
    /* A truncated structure means the defaults for what it lacks: the same
     * answer as no options at all. */
    {
        union { mf_icp_options t; unsigned char b[sizeof(mf_icp_options) + FUTURE_BYTES]; } u;
        mf_similarity a, b;
        memset(&u, GARBAGE, sizeof u);
        mf_icp_options_init(&u.t, PREFIX(mf_icp_options, metric));
        CHECK(mf_icp(queries, index, &u.t, NULL, &a, NULL) == MF_OK);
        CHECK(mf_icp(queries, index, NULL, NULL, &b, NULL) == MF_OK);
        CHECK(memcmp(&a, &b, sizeof a) == 0);
    }
    /* ... and so do the getters' former names (mf_<handle>_get_<what> now). */
    {
        size_t v_old = 0, t_old = 0, t_new = 0, lm_old = 0;
        mf_mesh *old_face = NULL;
        CHECK(mf_mesh_counts(face, &v_old, &t_old) == MF_OK && v_old == v);
        CHECK(mf_mesh_get_counts(face, NULL, &t_new) == MF_OK && t_new == t_old);
        CHECK(mf_template_mesh(templ, &old_face, &lm_old) == MF_OK && lm_old == 68);
        mf_mesh_destroy(old_face);
    }

    /* A model of three people (tetrahedra), and a fit. */
    {
        mf_mesh *people[3] = {tetrahedron(1.0), tetrahedron(1.3), tetrahedron(0.8)};
        const char *ids[3] = {"a", "b", "c"};
        const char *exprs[3] = {"neutral", "neutral", "neutral"};
        mf_model *model = NULL;
        mf_fit *fit = NULL;
        int i;
        CHECK(mf_model_build((const mf_mesh *const *)people, ids, exprs, 3, NULL, &model) == MF_OK);
        CHECK_OPTIONS(mf_model_build_options, mf_model_build_options_init, identity_components,
                      build_and_free(people, ids, exprs, o));
        CHECK_OPTIONS(mf_fit_options, mf_fit_options_init, identity_components, fit_and_free(model, people[1], o));
        CHECK(mf_model_fit(model, people[1], NULL, 0, NULL, &fit) == MF_OK);
        CHECK_REPORT(mf_model_info, vertices, mf_model_get_info(model, r));
        CHECK_REPORT(mf_fit_summary, rms_residual, mf_fit_get_summary(fit, r));
        mf_fit_destroy(fit);
        mf_model_destroy(model);
        for (i = 0; i < 3; i++) mf_mesh_destroy(people[i]);
    }

    /* Reports. */
    CHECK_REPORT(mf_repair_report, vertices_in, mf_mesh_repair(mesh, NULL, r));
    CHECK_REPORT(mf_topology_info, edges, mf_mesh_topology(mesh, r));
    CHECK_REPORT(mf_icp_report, iterations, mf_icp(queries, index, NULL, NULL, &sim, r));
    CHECK_REPORT(mf_robust_alignment_report, inliers,
                 mf_similarity_from_landmarks_robust(queries, queries, 1, &sim, NULL, r));
    CHECK_REPORT(mf_correspondence_report, accepted,
                 mf_find_correspondences(face, index, NULL, (mf_points_buffer){NULL, 0, 0, 0, MF_SCALAR_FLOAT64},
                                         NULL, NULL, r));

    /* An input structure of output arrays: a truncated one has no
     * distances, whatever its memory holds past the prefix. */
    {
        union { mf_closest_points_out t; unsigned char b[sizeof(mf_closest_points_out) + FUTURE_BYTES]; } u;
        memset(&u, GARBAGE, sizeof u);
        u.t.struct_size = PREFIX(mf_closest_points_out, points);
        u.t.points = (mf_points_buffer){closest, 68, 24, 8, MF_SCALAR_FLOAT64};
        closest[0] = -1;
        distances[0] = -1;
        CHECK(mf_surface_index_closest_points(index, queries, INFINITY, &u.t) == MF_OK);
        CHECK(closest[0] != -1 && distances[0] == -1);
        memset(&u, 0, sizeof u);
        u.t.struct_size = sizeof u;
        u.t.distances = distances;
        CHECK(mf_surface_index_closest_points(index, queries, INFINITY, &u.t) == MF_OK && distances[0] >= 0);
        u.b[sizeof(mf_closest_points_out) + 4] = 1;
        CHECK(mf_surface_index_closest_points(index, queries, INFINITY, &u.t) == MF_ERROR_INVALID_ARGUMENT);
    }

    /* Registration: the built-in template onto its own mesh, given its landmarks. */
    {
        mf_registration *reg = NULL;
        CHECK(mf_register(templ, face, queries, NULL, &reg) == MF_OK);
        CHECK_REPORT(mf_registration_metrics, iod, mf_registration_get_metrics(reg, r));
        mf_registration_destroy(reg);
        CHECK_OPTIONS(mf_registration_options, mf_registration_options_init, use_prior,
                      register_and_free(templ, face, queries, o));
    }

    /* The deprecated *_default names still work until 1.0. */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
#endif
    {
        mf_fit_options a, b;
        memset(&a, 0, sizeof a);
        memset(&b, 0, sizeof b);
        CHECK(mf_fit_options_default(&a) == MF_OK && mf_fit_options_init(&b, sizeof b) == MF_OK);
        CHECK(memcmp(&a, &b, sizeof a) == 0);
    }

    mf_surface_index_destroy(index);
    mf_mesh_destroy(face);
    mf_mesh_destroy(mesh);
    mf_template_destroy(templ);
    if (failures) {
        fprintf(stderr, "%d check(s) failed\n", failures);
        return 1;
    }
    printf("versioned structures: every check holds\n");
    return 0;
}
