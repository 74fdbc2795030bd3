# libFuzzer targets for the parsers that read untrusted input: the scene JSON parser (with the
# shade-tree compiler), the glTF importer, the scene bundle (zip) reader, the OBJ/MTL loader,
# image headers (texture loading under a memory budget) and the shade-tree compiler on its own.
# A separate project because it must be built with clang
# (-fsanitize=fuzzer); it compiles only the sources those parsers need, instrumented with
# AddressSanitizer and UndefinedBehaviorSanitizer. Built and run by fuzz/run.sh.
cmake_minimum_required(VERSION 3.20)
project(rendernode_fuzz LANGUAGES CXX)

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (configure with -DCMAKE_CXX_COMPILER=clang++)")
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
get_filename_component(RENDERNODE_SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/.. ABSOLUTE)

find_package(absl CONFIG REQUIRED)
find_package(OpenImageIO REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(tinyobjloader CONFIG REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(TBB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)

set(sanitize -fsanitize=address,undefined -fno-sanitize-recover=undefined
             -fno-omit-frame-pointer)

# Instrumented like the fuzzers (coverage + sanitizers); each shared source is compiled once,
# not once per fuzzer.
function(rendernode_fuzz_library name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
  add_library(${name} STATIC ${F_SOURCES})
  target_include_directories(${name} PUBLIC ${RENDERNODE_SOURCE_DIR})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer-no-link ${sanitize})
  target_link_libraries(${name} PUBLIC ${F_LIBS})
endfunction()

function(rendernode_fuzzer name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${F_SOURCES})
  target_include_directories(${name} PRIVATE ${RENDERNODE_SOURCE_DIR})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer-no-link ${sanitize})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer ${sanitize})
  target_link_libraries(${name} PRIVATE ${F_LIBS})
endfunction()

set(src ${RENDERNODE_SOURCE_DIR})
set(r ${src}/renderer)
# What loading any asset needs: the file gate, bounded JSON, the resource manager.
rendernode_fuzz_library(fuzz_assets
  SOURCES ${r}/io/file_gate.cc ${src}/common/json_text.cc ${src}/common/temp_file.cc
          ${r}/io/resource_manager.cc ${r}/io/obj_reader.cc ${r}/scene/scene.cc ${r}/camera/camera.cc
          ${r}/camera/realistic_lens.cc ${r}/core/content_hash.cc ${r}/core/transform.cc
          ${r}/core/optics.cc ${r}/core/sampling.cc ${r}/scene/mip_texture.cc
          ${r}/io/oiio_module.cc ${r}/io/oiio_module_loader.cc
  LIBS OpenImageIO::OpenImageIO tinyobjloader::tinyobjloader nlohmann_json::nlohmann_json
       TBB::tbb OpenSSL::Crypto absl::flat_hash_map absl::status absl::statusor absl::strings
       absl::str_format)
# The shade-tree compiler.
rendernode_fuzz_library(fuzz_shade_compiler
  SOURCES ${r}/shade/shade_tree.cc ${r}/shade/graph_vocabulary.cc ${r}/shade/dead_code.cc
          ${r}/shade/printer.cc ${r}/shade/static_cost.cc
  LIBS fuzz_assets)
# The CPU backends a scene's materials are compiled to, and glTF import.
rendernode_fuzz_library(fuzz_materials
  SOURCES ${r}/shade/backends/vm.cc ${r}/shade/backends/emit.cc ${r}/shade/shade_material.cc
          ${r}/shade/backends/native.cc ${r}/io/material_loader.cc ${r}/io/gltf_import.cc
  LIBS fuzz_shade_compiler TinyGLTF::TinyGLTF ${CMAKE_DL_LIBS})

rendernode_fuzzer(fuzz_scene_parser
  SOURCES scene_parser_fuzzer.cc ${r}/io/scene_loader.cc ${r}/scene/primitives.cc
          ${r}/core/spectrum.cc ${r}/io/spectrum_file.cc ${r}/lights/environment_map.cc
  LIBS fuzz_materials)
rendernode_fuzzer(fuzz_gltf_import SOURCES gltf_import_fuzzer.cc LIBS fuzz_materials)
rendernode_fuzzer(fuzz_bundle_reader
  SOURCES bundle_reader_fuzzer.cc ${src}/server/bundles/bundle_store.cc ${src}/common/temp_file.cc
  LIBS PkgConfig::LIBZIP OpenSSL::Crypto absl::status absl::statusor absl::strings)
rendernode_fuzzer(fuzz_obj_loader SOURCES obj_loader_fuzzer.cc LIBS fuzz_assets)
rendernode_fuzzer(fuzz_obj_reader SOURCES obj_reader_fuzzer.cc LIBS fuzz_assets)
rendernode_fuzzer(fuzz_image_header SOURCES image_header_fuzzer.cc LIBS fuzz_assets)
rendernode_fuzzer(fuzz_shade_graph SOURCES shade_graph_fuzzer.cc LIBS fuzz_shade_compiler)
