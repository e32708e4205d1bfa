cmake_minimum_required(VERSION 3.22)
project(natmo VERSION 0.1.0 LANGUAGES CXX)

# ---- options ---------------------------------------------------------------
option(NATMO_BUILD_TESTS "Build the GoogleTest suites" ON)
option(NATMO_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)
option(NATMO_BUILD_FUZZERS "Build libFuzzer targets (needs clang)" OFF)
option(NATMO_WERROR "Treat warnings as errors (CI)" OFF)
set(NATMO_SANITIZE "" CACHE STRING "Sanitizers to enable, e.g. address,undefined")
# Optimisation flag for client/ and tests/ alone (e.g. -O0). The sanitizer tree of
# scripts/test uses -O0 there: the CLI tools and tests are about half of its compile time
# (CLI11, JSON and gRPC templates) and run none of the hot code, which core/ and server/
# keep at the build type's level.
set(NATMO_GLUE_OPT "" CACHE STRING "Optimisation flag for client/ and tests/ only (empty: the build type's)")
# Optimisation flag for the GoogleTest executables alone (never the benchmarks): the
# Release stage of scripts/test builds them at -O0, 39% less compile time for code that
# only drives core/ and server/.
set(NATMO_TEST_OPT "" CACHE STRING "Optimisation flag for the unit-test executables only (empty: as NATMO_GLUE_OPT)")
# scripts/test configures with -DCMAKE_UNITY_BUILD=ON (the CLI's and service's sources
# compiled together: a third less CPU for them); core/ and the generated protobuf code
# opt out, so training's floating-point results, and the byte-reproducible default
# model, do not depend on it.
# Vector ISA for the numeric kernels (AVX2 + FMA = x86-64-v3: every x86 server since
# 2013). Set to "" for a generic x86-64 build.
set(NATMO_ARCH "x86-64-v3" CACHE STRING "Value for -march (empty: compiler default)")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

include(cmake/NatmoWarnings.cmake)
include(cmake/NatmoEmbed.cmake)

# ---- dependencies: all from Debian packages ----------------------------------
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Protobuf REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(GRPCPP REQUIRED IMPORTED_TARGET grpc++)
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
# Motion-file readers (core/motion): FBX and Collada, glTF, AMASS .npz archives. libzip by
# pkg-config: Debian's CMake package names its command-line tools, which libzip-dev does
# not install.
find_package(assimp 5 REQUIRED)
find_path(TINYGLTF_INCLUDE_DIR tiny_gltf.h REQUIRED)  # libtinygltf-dev: its header only (core/motion/tinygltf_impl.cc)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)

if(NATMO_ARCH AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  add_compile_options(-march=${NATMO_ARCH})
endif()

if(NATMO_SANITIZE)
  add_compile_options(-fsanitize=${NATMO_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${NATMO_SANITIZE})
endif()

if(NATMO_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "NATMO_BUILD_FUZZERS needs clang (CXX=clang++)")
  endif()
  # Instrument the libraries for coverage; the fuzz targets add the libFuzzer main.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

enable_testing()

# proto added with the model bundle (issue 3)
add_subdirectory(proto)
add_subdirectory(core)
add_subdirectory(client)
add_subdirectory(server)
if(NATMO_BUILD_TESTS)
  add_subdirectory(tests)
endif()

