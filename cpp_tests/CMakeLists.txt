# C++ tests of morphface against CGAL, OpenMesh, PCL, OpenCV and Eigen,
# linking the *installed* package:
#   cmake -S cpp_tests -B build/cpp_tests -DCMAKE_PREFIX_PATH=<morphface prefix>
#   cmake --build build/cpp_tests && ctest --test-dir build/cpp_tests
cmake_minimum_required(VERSION 3.16)
project(morphface_cpp_tests C CXX)  # C enabled, or PCL disables PNG with a warning
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(MorphFace 0.1 REQUIRED)
find_package(GTest REQUIRED)
find_package(CGAL REQUIRED)
find_package(OpenMesh CONFIG REQUIRED)  # CONFIG: CGAL puts its own FindOpenMesh on the module path; Debian's config has no version file
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core)
# common kdtree search registration keep VTK off the link line.
find_package(PCL 1.10 REQUIRED COMPONENTS common io kdtree search registration)

# AddressSanitizer + UndefinedBehaviorSanitizer for the tests (the Rust
# library itself is not instrumented; its allocations go through malloc, so
# ASan still sees every buffer the C API hands over).
option(MORPHFACE_SANITIZE "Build the tests with ASan and UBSan" OFF)
if(MORPHFACE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

get_filename_component(MORPHFACE_SOURCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)

# One small library per reference implementation, so tests compile quickly.
add_library(cgal_reference STATIC reference/cgal_reference.cpp)
target_link_libraries(cgal_reference PUBLIC CGAL::CGAL)
add_library(openmesh_reference STATIC reference/openmesh_reference.cpp)
target_link_libraries(openmesh_reference PUBLIC OpenMeshCore)
target_compile_definitions(openmesh_reference PRIVATE _USE_MATH_DEFINES)
add_library(pcl_reference STATIC reference/pcl_reference.cpp)
target_include_directories(pcl_reference PUBLIC ${PCL_INCLUDE_DIRS})
target_link_libraries(pcl_reference PUBLIC ${PCL_LIBRARIES} Eigen3::Eigen)

function(morphface_test name)
  add_executable(${name} ${ARGN})
  target_compile_definitions(${name} PRIVATE MORPHFACE_SOURCE_DIR="${MORPHFACE_SOURCE_DIR}")
  target_link_libraries(${name} PRIVATE MorphFace::morphface GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

include(GoogleTest)
enable_testing()
morphface_test(test_geometry_references test_geometry_references.cpp)
target_link_libraries(test_geometry_references PRIVATE cgal_reference openmesh_reference)
morphface_test(test_io_round_trip test_io_round_trip.cpp)
target_link_libraries(test_io_round_trip PRIVATE openmesh_reference)
morphface_test(test_spatial_references test_spatial_references.cpp)
target_link_libraries(test_spatial_references PRIVATE cgal_reference pcl_reference)
morphface_test(test_c_api test_c_api.cpp)
morphface_test(test_c_api_spatial test_c_api_spatial.cpp)
morphface_test(test_register test_register.cpp)
set(MORPHFACE_CLI "${MORPHFACE_SOURCE_DIR}/target/release/morphface" CACHE FILEPATH "the morphface program the tests call")
target_compile_definitions(test_register PRIVATE MORPHFACE_CLI="${MORPHFACE_CLI}")
morphface_test(test_model test_model.cpp)
target_link_libraries(test_model PRIVATE Eigen3::Eigen)
morphface_test(test_threads test_threads.cpp)
morphface_test(test_adapters test_adapters.cpp test_adapter_headers.cpp)
target_include_directories(test_adapters PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(test_adapters PRIVATE Eigen3::Eigen opencv_core ${PCL_LIBRARIES})

# Versioned structures as older and newer headers declare them (plain C).
add_executable(test_abi_versions test_abi_versions.c)
target_link_libraries(test_abi_versions PRIVATE MorphFace::morphface)
target_compile_definitions(test_abi_versions PRIVATE MORPHFACE_SOURCE_DIR="${MORPHFACE_SOURCE_DIR}")
add_test(NAME abi_versions COMMAND test_abi_versions)

# The static library must link with nothing but its declared dependencies.
add_executable(test_static_link test_static_link.c)
target_link_libraries(test_static_link PRIVATE MorphFace::morphface_static)
add_test(NAME static_link COMMAND test_static_link)

# Benchmark (not a test): load and Laplacian times against OpenMesh.
add_executable(bench_mesh bench_mesh.cpp)
target_compile_definitions(bench_mesh PRIVATE MORPHFACE_SOURCE_DIR="${MORPHFACE_SOURCE_DIR}")
target_link_libraries(bench_mesh PRIVATE MorphFace::morphface openmesh_reference)

# The README's quick start, compiled and run.
add_executable(readme_quick_start readme_quick_start.cpp)
target_include_directories(readme_quick_start PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(readme_quick_start PRIVATE MorphFace::morphface ${PCL_LIBRARIES})
add_test(NAME readme_quick_start
         COMMAND sh -c "cp '${MORPHFACE_SOURCE_DIR}/data/template/ict_neutral.ply' scan.ply && '$<TARGET_FILE:readme_quick_start>'"
         WORKING_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}")

add_executable(bench_spatial bench_spatial.cpp)
target_compile_definitions(bench_spatial PRIVATE MORPHFACE_SOURCE_DIR="${MORPHFACE_SOURCE_DIR}")
target_link_libraries(bench_spatial PRIVATE MorphFace::morphface cgal_reference pcl_reference)
