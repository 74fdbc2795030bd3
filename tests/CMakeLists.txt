# GoogleTest suites, one binary per module; ctest runs every test case.
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(rendernode_test_util INTERFACE)
target_include_directories(rendernode_test_util INTERFACE ${PROJECT_SOURCE_DIR})
target_compile_definitions(rendernode_test_util INTERFACE
    RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    RENDERNODE_DAEMON_PATH="$<TARGET_FILE:rendernoded>"
    RENDERNODE_CLI_PATH="$<TARGET_FILE:rendernode>")

function(rendernode_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE rendernode_test_util rendernode::warnings
                                        GTest::gtest GTest::gtest_main ${ARG_LIBS})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

rendernode_add_test(renderer_tests
  SOURCES renderer/chi2.cc renderer/bsdf_test.cc renderer/integrator_test.cc
          renderer/scene_loader_test.cc renderer/outputs_test.cc renderer/performance_image_test.cc
          renderer/cost_partition_test.cc renderer/performance_warp_test.cc
          renderer/raster_counter_test.cc renderer/cost_model_test.cc
          renderer/performance_blend_test.cc renderer/checkpoint_test.cc renderer/camera_test.cc
          renderer/spectrum_test.cc renderer/environment_map_test.cc
          renderer/mesh_light_test.cc renderer/realistic_lens_test.cc
          renderer/hostile_input_test.cc renderer/technique_test.cc renderer/techniques_test.cc
          renderer/media_test.cc renderer/adaptive_sampling_test.cc renderer/lights_test.cc
          renderer/obj_reader_test.cc
  LIBS rendernode::renderer GTest::gmock OpenImageIO::OpenImageIO nlohmann_json::nlohmann_json
       ZLIB::ZLIB absl::strings tinyobjloader::tinyobjloader)

rendernode_add_test(shade_tree_tests
  SOURCES renderer/shade_tree_test.cc renderer/shade_material_test.cc renderer/gltf_test.cc
  LIBS rendernode::renderer GTest::gmock nlohmann_json::nlohmann_json TinyGLTF::TinyGLTF
       absl::strings OpenImageIO::OpenImageIO)

rendernode_add_test(common_tests
  SOURCES common/temp_file_test.cc
  LIBS rendernode::common GTest::gmock)

rendernode_add_test(db_tests
  SOURCES db/sqlite_job_store_test.cc
  LIBS rendernode::db)

rendernode_add_test(server_tests
  SOURCES server/job_manager_test.cc server/config_file_test.cc server/bundle_store_test.cc
          server/scheduler_test.cc server/node_capacity_test.cc server/technique_costs_test.cc
          server/idle_logic_test.cc server/deadline_test.cc
  LIBS rendernode::server GTest::gmock PkgConfig::LIBZIP)

# The reflection protocol the tests speak to the daemon (health comes with rendernode::proto).
set(test_proto_dir ${CMAKE_CURRENT_SOURCE_DIR}/proto)
set(test_gen_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(test_proto_srcs)
foreach(proto grpc/reflection/v1alpha/reflection)
  get_filename_component(proto_subdir ${proto} DIRECTORY)
  file(MAKE_DIRECTORY ${test_gen_dir}/${proto_subdir})
  set(outputs ${test_gen_dir}/${proto}.pb.cc ${test_gen_dir}/${proto}.pb.h
              ${test_gen_dir}/${proto}.grpc.pb.cc ${test_gen_dir}/${proto}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND protobuf::protoc ARGS --proto_path=${test_proto_dir} --cpp_out=${test_gen_dir}
            --grpc_out=${test_gen_dir} --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
            ${test_proto_dir}/${proto}.proto
    DEPENDS ${test_proto_dir}/${proto}.proto)
  list(APPEND test_proto_srcs ${outputs})
endforeach()
add_library(rendernode_test_protos ${test_proto_srcs})
target_include_directories(rendernode_test_protos PUBLIC ${test_gen_dir})
target_link_libraries(rendernode_test_protos PUBLIC rendernode::proto protobuf::libprotobuf gRPC::grpc++)

rendernode_add_test(integration_tests
  SOURCES integration/daemon_process.cc integration/daemon_test.cc integration/cli_test.cc
          integration/node_control_test.cc integration/tls_test.cc integration/crash_test.cc
          integration/hostile_test.cc integration/idle_test.cc
  LIBS rendernode::proto rendernode_test_protos rendernode::renderer GTest::gmock PkgConfig::LIBZIP)
add_dependencies(integration_tests rendernoded rendernode)

# A short bounded libFuzzer run of the scene parser and the bundle reader on their seed corpora
# (clang build in <build>/fuzz; longer runs: fuzz/run.sh SECONDS).
add_test(NAME fuzz_smoke COMMAND ${PROJECT_SOURCE_DIR}/fuzz/run.sh 10)
set_tests_properties(fuzz_smoke PROPERTIES
    ENVIRONMENT "RENDERNODE_FUZZ_BUILD=${CMAKE_BINARY_DIR}/fuzz" TIMEOUT 900)

# Formatting is part of the suite: every C++ file must match .clang-format.
find_program(CLANG_FORMAT clang-format)
if(CLANG_FORMAT)
  add_test(NAME format_check
           COMMAND ${CMAKE_COMMAND} -DCLANG_FORMAT=${CLANG_FORMAT} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                   -P ${PROJECT_SOURCE_DIR}/cmake/check_format.cmake)
endif()

# No function over 150 lines outside table-like code (deploy/function_lengths.py lists them).
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME function_length_check
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/deploy/function_lengths.py)
  # Each folder includes only the layers below it (docs/architecture.md).
  add_test(NAME layering_check
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/deploy/check_layering.py)
endif()

# The benchmark must keep working; a quick run checks that (its numbers are not asserted).
add_test(NAME render_bench_runs COMMAND render_bench --quick)
add_test(NAME rpc_load_runs COMMAND rpc_load --quick)
add_test(NAME bvh_reuse_runs COMMAND bvh_reuse --quick)
add_test(NAME load_balance_runs COMMAND load_balance --quick)
add_test(NAME shade_tree_bench_runs COMMAND shade_tree --quick)

# Python tests (unittest) against real daemons: the Python client, the standard gRPC tools,
# OpenCue with the real RQD, and Slurm. Each finds tests/python's helpers and the built client
# on its path. Tools a test needs and does not find make it skip, saying which.
if(RENDERNODE_PYTHON)
  function(rendernode_python_test name tests_dir timeout)
    add_test(NAME ${name} COMMAND ${RENDERNODE_PYTHON} -m unittest discover -v -s ${tests_dir})
    set_tests_properties(${name} PROPERTIES TIMEOUT ${timeout} ${ARGN}
        ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python:${CMAKE_CURRENT_SOURCE_DIR}/python:${PROJECT_SOURCE_DIR}/integrations/opencue;RENDERNODE_DAEMON=$<TARGET_FILE:rendernoded>;RENDERNODE_CLI=$<TARGET_FILE:rendernode>;RENDERNODE_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  endfunction()
  rendernode_python_test(python_client_test ${PROJECT_SOURCE_DIR}/client/python/tests 300)
  rendernode_python_test(grpc_tools_test ${CMAKE_CURRENT_SOURCE_DIR}/python 300)
  # RQD's and Slurm's ports come from their config files: these two do not run beside others.
  rendernode_python_test(opencue_test ${PROJECT_SOURCE_DIR}/integrations/opencue/tests 600
                         RUN_SERIAL ON)
  rendernode_python_test(slurm_test ${PROJECT_SOURCE_DIR}/integrations/slurm/tests 600
                         RUN_SERIAL ON)
endif()
