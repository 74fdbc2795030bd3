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
          renderer/scene_loader_test.cc renderer/outputs_test.cc
  LIBS rendernode::renderer GTest::gmock)
