/* Loads a face mesh, repairs it, and prints what a registration pipeline
 * wants to know first: size, units, boundaries, and the cotangent Laplacian.
 *
 *   mesh_report scan.ply
 */
#include <morphface.h>

#include <stdio.h>
#include <stdlib.h>

#define CHECK(call)                                                                          \
    do {                                                                                     \
        mf_status s_ = (call);                                                               \
        if (s_ != MF_OK) {                                                                   \
            fprintf(stderr, "%s: %s (%s)\n", #call, mf_last_error_message(), mf_status_name(s_)); \
            goto fail;                                                                       \
        }                                                                                    \
    } while (0)

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s MESH\n", argv[0]);
        return 2;
    }
    if (mf_abi_version() != MF_ABI_VERSION) {
        fprintf(stderr, "library ABI %u, header ABI %d\n", mf_abi_version(), MF_ABI_VERSION);
        return 1;
    }
    mf_mesh *mesh = NULL;
    size_t *offsets = NULL, *row_offsets = NULL;
    uint32_t *loop_vertices = NULL, *columns = NULL;
    double *values = NULL;
    CHECK(mf_mesh_load(argv[1], &mesh));

    mf_repair_report report = {0};
    report.struct_size = sizeof report;
    CHECK(mf_mesh_repair(mesh, NULL, &report));
    printf("%s (morphface %s)\n", argv[1], mf_version_string());
    printf("  repaired: %zu -> %zu vertices, %zu -> %zu triangles (%zu unreferenced removed, %zu non-manifold edges)\n",
           report.vertices_in, report.vertices_out, report.triangles_in, report.triangles_out,
           report.unreferenced_vertices_removed, report.non_manifold_edges);

    double lo[3], hi[3], edge = 0;
    CHECK(mf_mesh_bounding_box(mesh, lo, hi));
    CHECK(mf_mesh_mean_edge_length(mesh, &edge));
    printf("  bounding box %.4g x %.4g x %.4g, mean edge %.4g (units of the file)\n", hi[0] - lo[0], hi[1] - lo[1],
           hi[2] - lo[2], edge);

    /* Variable-size results: ask for the size, then fill. */
    size_t loops = 0, nverts = 0;
    CHECK(mf_mesh_boundary_loops(mesh, NULL, 0, NULL, 0, &loops, &nverts));
    offsets = malloc((loops + 1) * sizeof *offsets);
    loop_vertices = malloc((nverts ? nverts : 1) * sizeof *loop_vertices);
    CHECK(mf_mesh_boundary_loops(mesh, offsets, loops + 1, loop_vertices, nverts, &loops, &nverts));
    printf("  %zu boundary loops:", loops);
    for (size_t i = 0; i < loops && i < 8; ++i) printf(" %zu", offsets[i + 1] - offsets[i]);
    printf("\n");

    size_t rows = 0, nnz = 0;
    CHECK(mf_mesh_laplacian(mesh, MF_LAPLACIAN_COTANGENT, NULL, 0, NULL, NULL, 0, &rows, &nnz));
    row_offsets = malloc((rows + 1) * sizeof *row_offsets);
    columns = malloc(nnz * sizeof *columns);
    values = malloc(nnz * sizeof *values);
    CHECK(mf_mesh_laplacian(mesh, MF_LAPLACIAN_COTANGENT, row_offsets, rows + 1, columns, values, nnz, &rows, &nnz));
    double worst = 0;
    for (size_t i = 0; i < rows; ++i) {
        double sum = 0;
        for (size_t k = row_offsets[i]; k < row_offsets[i + 1]; ++k) sum += values[k];
        if (sum < 0) sum = -sum;
        if (sum > worst) worst = sum;
    }
    printf("  cotangent Laplacian %zu x %zu, %zu nonzeros, largest |row sum| %.1e\n", rows, rows, nnz, worst);

    /* Errors come back as a status and a message, never as a crash. */
    mf_mesh *missing = NULL;
    mf_status s = mf_mesh_load("/no/such/scan.ply", &missing);
    printf("  loading a missing file: %s: %s\n", mf_status_name(s), mf_last_error_message());

    free(offsets), free(loop_vertices), free(row_offsets), free(columns), free(values);
    mf_mesh_destroy(mesh);
    return s == MF_ERROR_IO && worst < 1e-9 ? 0 : 1;
fail:
    free(offsets), free(loop_vertices), free(row_offsets), free(columns), free(values);
    mf_mesh_destroy(mesh);
    return 1;
}
