cmake_minimum_required(VERSION 3.25)
project(rendernode VERSION 0.1.0 LANGUAGES CXX)

# Release unless told otherwise: the renderer is unusably slow without optimisation.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(RENDERNODE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(RENDERNODE_BUILD_BENCH "Build the benchmarks under bench/" ON)

find_package(Threads REQUIRED)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(OpenImageIO REQUIRED)  # only in librendernode_oiio.so (renderer/io)
find_package(OpenEXR CONFIG REQUIRED)
find_package(PNG REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(tinyobjloader CONFIG REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(ZLIB REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc video quality)
find_package(prometheus-cpp CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET sqlite3)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
# libzip's CMake package names tools (zipcmp, ...) that Debian ships separately: use pkg-config.
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)

# Warnings as a usage requirement, never a global flag.
add_library(rendernode_warnings INTERFACE)
add_library(rendernode::warnings ALIAS rendernode_warnings)
target_compile_options(rendernode_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                                                     -Wnon-virtual-dtor -Wno-unused-parameter)

# Code generation for the project's own code, also a usage requirement: math functions never
# set errno (nothing reads it after them) and floating point never traps (nothing unmasks its
# exceptions), so a square root is one instruction and branches on floats can become selects.
# Neither changes a result: every bundled scene renders the same bits with and without them.
add_library(rendernode_codegen INTERFACE)
add_library(rendernode::codegen ALIAS rendernode_codegen)
target_compile_options(rendernode_codegen INTERFACE -fno-math-errno -fno-trapping-math)

# One folder's library: rendernode_<layer>_<name>, alias rendernode::<layer>_<name>, with the
# project root on its include path and the folder's dependencies as usage requirements.
function(rendernode_folder_library layer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  set(target rendernode_${layer}_${name})
  add_library(${target} ${ARG_SOURCES})
  add_library(rendernode::${layer}_${name} ALIAS ${target})
  target_include_directories(${target} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${target}
      PUBLIC rendernode::common ${ARG_PUBLIC}
      PRIVATE rendernode::warnings rendernode::codegen absl::strings absl::str_format ${ARG_PRIVATE})
endfunction()

add_subdirectory(common)
add_subdirectory(proto)
add_subdirectory(renderer)
add_subdirectory(db)
add_subdirectory(server)
add_subdirectory(client)

if(RENDERNODE_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(RENDERNODE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
