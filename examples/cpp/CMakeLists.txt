# A C++ program using an installed morphface with Eigen:
#   cmake -S examples/cpp -B build/example_cpp -DCMAKE_PREFIX_PATH=<prefix> && cmake --build build/example_cpp
cmake_minimum_required(VERSION 3.16)
project(morphface_example_cpp CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(MorphFace 0.1 REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
add_executable(smooth_face smooth_face.cpp)
target_link_libraries(smooth_face PRIVATE MorphFace::morphface Eigen3::Eigen)
# The same program against the static library.
add_executable(smooth_face_static smooth_face.cpp)
target_link_libraries(smooth_face_static PRIVATE MorphFace::morphface_static Eigen3::Eigen)
