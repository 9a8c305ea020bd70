# A C program using an installed morphface:
#   cmake -S examples/c -B build/example_c -DCMAKE_PREFIX_PATH=<prefix> && cmake --build build/example_c
cmake_minimum_required(VERSION 3.16)
project(morphface_example_c C)
find_package(MorphFace 0.1 REQUIRED)
add_executable(mesh_report mesh_report.c)
target_link_libraries(mesh_report PRIVATE MorphFace::morphface)
