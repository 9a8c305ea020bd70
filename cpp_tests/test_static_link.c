/* Links against libmorphface.a alone and runs one call: proves the static
 * library's declared system dependencies are complete. Plain C. */
#include <morphface.h>
#include <stdio.h>

int main(void) {
    const double p[] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const uint32_t t[] = {0, 1, 2};
    mf_points_view v = {p, 3, 24, 8, MF_SCALAR_FLOAT64};
    mf_indices_view f = {t, 1, 12, 4, MF_INDEX_UINT32};
    mf_mesh *m = NULL;
    if (mf_mesh_create(v, f, &m) != MF_OK) {
        fprintf(stderr, "create failed: %s\n", mf_last_error_message());
        return 1;
    }
    double area = 0;
    int ok = mf_mesh_face_areas(m, &area, 1) == MF_OK && area == 0.5 && mf_abi_version() == MF_ABI_VERSION;
    mf_mesh_destroy(m);
    printf("static library %s: area %.1f\n", mf_version_string(), area);
    return ok ? 0 : 1;
}
