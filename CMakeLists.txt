# Builds the morphface Rust crate with cargo and packages it for CMake users:
#   cmake -S . -B build && cmake --build build && cmake --install build --prefix /opt/morphface
# then, in a consumer:  find_package(MorphFace 0.1 REQUIRED)
#                       target_link_libraries(app PRIVATE MorphFace::morphface)   # or ::morphface_static
# It also works through add_subdirectory(morphface), which defines the same targets.
cmake_minimum_required(VERSION 3.16)
# The version is Cargo.toml's, the ABI number src/ffi/version.rs's: one source each.
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/Cargo.toml" _cargo_version REGEX "^version = \"[0-9]+\\.[0-9]+\\.[0-9]+\"" LIMIT_COUNT 1)
string(REGEX REPLACE "^version = \"([0-9.]+)\"" "\\1" _cargo_version "${_cargo_version}")
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/src/ffi/version.rs" _abi REGEX "^pub const MF_ABI_VERSION: u32 = [0-9]+;")
string(REGEX REPLACE "^pub const MF_ABI_VERSION: u32 = ([0-9]+).*$" "\\1" _abi "${_abi}")
if(NOT _cargo_version MATCHES "^[0-9]+\\.[0-9]+\\.[0-9]+$" OR NOT _abi MATCHES "^[0-9]+$")
  message(FATAL_ERROR "cannot read the version from Cargo.toml ('${_cargo_version}') or the ABI number from src/ffi/version.rs ('${_abi}')")
endif()
project(MorphFace VERSION ${_cargo_version} LANGUAGES C CXX
        DESCRIPTION "3D morphable models of human faces with expressions")

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
find_package(Threads REQUIRED)

set(MORPHFACE_ABI_VERSION ${_abi})
find_program(CARGO cargo HINTS $ENV{HOME}/.cargo/bin REQUIRED)
set(MORPHFACE_CARGO_TARGET_DIR "${CMAKE_CURRENT_BINARY_DIR}/cargo" CACHE PATH "cargo --target-dir for the Rust build")
set(MORPHFACE_CARGO_PROFILE release CACHE STRING "cargo profile (release or dev)")
set(_profile_dir ${MORPHFACE_CARGO_PROFILE})
if(_profile_dir STREQUAL "dev")
  set(_profile_dir debug)
endif()
set(_out "${MORPHFACE_CARGO_TARGET_DIR}/${_profile_dir}")
set(MORPHFACE_SHARED "${_out}/${CMAKE_SHARED_LIBRARY_PREFIX}morphface${CMAKE_SHARED_LIBRARY_SUFFIX}")
set(MORPHFACE_STATIC "${_out}/${CMAKE_STATIC_LIBRARY_PREFIX}morphface${CMAKE_STATIC_LIBRARY_SUFFIX}")
# The libraries a Rust static library needs on the consumer's link line
# (`cargo rustc -- --print native-static-libs`); stdc++ for meshoptimizer,
# which the scan resampling compiles in.
set(MORPHFACE_STATIC_DEPS Threads::Threads dl m rt util stdc++)

# BFM 2017 / statismo HDF5 files (mf_model_load of a `.h5`): `bundled`
# compiles the HDF5 sources hdf5-metno-src ships into the library (cargo
# feature hdf5-static; nothing to install, about 3 minutes once), `system`
# links the system's HDF5 (cargo feature hdf5; Debian: libhdf5-dev), `off`
# leaves HDF5 out.
set(MORPHFACE_HDF5 bundled CACHE STRING "HDF5 for BFM 2017 files: bundled, system or off")
set_property(CACHE MORPHFACE_HDF5 PROPERTY STRINGS bundled system off)
if(MORPHFACE_HDF5 STREQUAL "bundled")
  set(_cargo_features --features hdf5-static)
elseif(MORPHFACE_HDF5 STREQUAL "system")
  set(_cargo_features --features hdf5)
  find_package(HDF5 REQUIRED COMPONENTS C)
  list(APPEND MORPHFACE_STATIC_DEPS ${HDF5_C_LIBRARIES})
elseif(MORPHFACE_HDF5 STREQUAL "off")
  set(_cargo_features "")
else()
  message(FATAL_ERROR "MORPHFACE_HDF5 is '${MORPHFACE_HDF5}'; expected bundled, system or off")
endif()
# The installed package's and pkg-config's view of the same list.
set(MORPHFACE_STATIC_DEPS_CONFIG "${MORPHFACE_STATIC_DEPS}")
list(TRANSFORM MORPHFACE_STATIC_DEPS REPLACE "^Threads::Threads$" "pthread" OUTPUT_VARIABLE _pc_deps)
list(TRANSFORM _pc_deps REPLACE "^([^/].*)$" "-l\\1")
string(JOIN " " MORPHFACE_PC_LIBS_PRIVATE ${_pc_deps})

# The shared library's SONAME follows the C ABI version (src/ffi/version.rs),
# so that consumers record the ABI name, not the development symlink.
set(_soname_flags "")
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  set(_soname_flags -C link-arg=-Wl,-soname,libmorphface.so.${MORPHFACE_ABI_VERSION})
endif()
# cargo decides itself what is out of date, so the command always runs.
add_custom_target(morphface_cargo ALL
  # --no-default-features: the library alone, without the CLI's crates. The C
  # libraries are crate types of this build only (Cargo.toml lists the rlib).
  COMMAND "${CARGO}" rustc --locked --lib --crate-type cdylib,staticlib --no-default-features ${_cargo_features}
          --profile ${MORPHFACE_CARGO_PROFILE}
          --manifest-path "${CMAKE_CURRENT_SOURCE_DIR}/Cargo.toml"
          --target-dir "${MORPHFACE_CARGO_TARGET_DIR}"
          -- ${_soname_flags}
  # Build-tree executables look the library up by its SONAME.
  COMMAND "${CMAKE_COMMAND}" -E create_symlink libmorphface.so "${_out}/libmorphface.so.${MORPHFACE_ABI_VERSION}"
  BYPRODUCTS "${MORPHFACE_SHARED}" "${MORPHFACE_STATIC}"
  WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
  COMMENT "cargo build morphface (${MORPHFACE_CARGO_PROFILE})"
  USES_TERMINAL)

# Build-tree targets, for add_subdirectory users.
add_library(morphface_shared_imported SHARED IMPORTED GLOBAL)
set_target_properties(morphface_shared_imported PROPERTIES
  IMPORTED_LOCATION "${MORPHFACE_SHARED}"
  IMPORTED_SONAME "libmorphface.so.${MORPHFACE_ABI_VERSION}"
  INTERFACE_INCLUDE_DIRECTORIES "${CMAKE_CURRENT_SOURCE_DIR}/include")
add_dependencies(morphface_shared_imported morphface_cargo)
add_library(morphface_static_imported STATIC IMPORTED GLOBAL)
set_target_properties(morphface_static_imported PROPERTIES
  IMPORTED_LOCATION "${MORPHFACE_STATIC}"
  INTERFACE_INCLUDE_DIRECTORIES "${CMAKE_CURRENT_SOURCE_DIR}/include"
  INTERFACE_LINK_LIBRARIES "${MORPHFACE_STATIC_DEPS}")
add_dependencies(morphface_static_imported morphface_cargo)
if(NOT TARGET MorphFace::morphface)
  add_library(MorphFace::morphface ALIAS morphface_shared_imported)
  add_library(MorphFace::morphface_static ALIAS morphface_static_imported)
endif()

# Installation: the shared library under its SONAME plus the development
# symlink, the static library, both headers, the CMake package and a pkg-config file.
install(FILES "${MORPHFACE_SHARED}" DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RENAME "libmorphface.so.${MORPHFACE_ABI_VERSION}")
install(CODE "execute_process(COMMAND \${CMAKE_COMMAND} -E create_symlink libmorphface.so.${MORPHFACE_ABI_VERSION}
  \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR}/libmorphface.so\")")
install(FILES "${MORPHFACE_STATIC}" DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES include/morphface.h include/morphface.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY include/morphface DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

set(MORPHFACE_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/MorphFace)
configure_package_config_file(cmake/MorphFaceConfig.cmake.in
  "${CMAKE_CURRENT_BINARY_DIR}/MorphFaceConfig.cmake"
  INSTALL_DESTINATION ${MORPHFACE_INSTALL_CMAKEDIR}
  PATH_VARS CMAKE_INSTALL_INCLUDEDIR CMAKE_INSTALL_LIBDIR)
# 0.x releases are compatible within a minor version only.
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/MorphFaceConfigVersion.cmake"
  COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/MorphFaceConfig.cmake"
              "${CMAKE_CURRENT_BINARY_DIR}/MorphFaceConfigVersion.cmake"
        DESTINATION ${MORPHFACE_INSTALL_CMAKEDIR})
configure_file(cmake/morphface.pc.in "${CMAKE_CURRENT_BINARY_DIR}/morphface.pc" @ONLY)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/morphface.pc" DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
