# morphface consumed through add_subdirectory (no install step):
#   cmake -S examples/subdirectory -B build/example_subdirectory && cmake --build build/example_subdirectory
cmake_minimum_required(VERSION 3.16)
project(morphface_example_subdirectory C)
add_subdirectory(../.. morphface)
add_executable(mesh_report_subdir ../c/mesh_report.c)
target_link_libraries(mesh_report_subdir PRIVATE MorphFace::morphface)
add_executable(mesh_report_subdir_static ../c/mesh_report.c)
target_link_libraries(mesh_report_subdir_static PRIVATE MorphFace::morphface_static)
