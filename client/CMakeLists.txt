# The rendernode CLI: shared pieces (connection, printing, uploads, local rendering) and one
# file per command under commands/. Local rendering lives in its own translation unit, away
# from the protobuf headers (they must not follow OpenImageIO's in one unit).
add_library(rendernode_client
    bundle_upload.cc cli.cc local_render.cc
    commands/command.cc commands/constants.cc commands/estimate.cc commands/fetch.cc commands/idle.cc
    commands/job.cc commands/jobs.cc commands/merge.cc commands/node_control.cc commands/performance_image.cc
    commands/render.cc commands/status.cc commands/upload.cc)
add_library(rendernode::client ALIAS rendernode_client)
target_include_directories(rendernode_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rendernode_client
    PUBLIC rendernode::proto CLI11::CLI11
    PRIVATE rendernode::renderer rendernode::warnings absl::str_format PkgConfig::LIBZIP)

# The commands share their heavy headers (gRPC, the generated stubs, CLI11): compiled as one
# unit they build in a fifth of the time of one unit each.
set_target_properties(rendernode_client PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
set_source_files_properties(bundle_upload.cc cli.cc local_render.cc
                            PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)

add_executable(rendernode main.cc)
target_link_libraries(rendernode PRIVATE rendernode::client rendernode::warnings CLI11::CLI11)

# The Python client (client/python): pip builds it into <build>/python, generating its gRPC
# code from proto/ with grpcio-tools. It needs the virtual environment deploy/install-python.sh
# makes; without one it is left out (and so are its tests).
set(RENDERNODE_VENV "${PROJECT_SOURCE_DIR}/.venv" CACHE PATH
    "Virtual environment with the Python client's requirements")
if(EXISTS "${RENDERNODE_VENV}/bin/python")
  set(RENDERNODE_PYTHON "${RENDERNODE_VENV}/bin/python" PARENT_SCOPE)
  set(python_stamp ${CMAKE_BINARY_DIR}/python/.built)
  file(GLOB python_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/rendernode_client/*.py)
  add_custom_command(
    OUTPUT ${python_stamp}
    COMMAND ${CMAKE_COMMAND} -E env RENDERNODE_PROTO_DIR=${PROJECT_SOURCE_DIR}/proto
            ${RENDERNODE_VENV}/bin/python -m pip install -q --disable-pip-version-check --no-deps
            --no-build-isolation --upgrade --target ${CMAKE_BINARY_DIR}/python
            ${CMAKE_CURRENT_SOURCE_DIR}/python
    COMMAND ${CMAKE_COMMAND} -E touch ${python_stamp}
    DEPENDS ${python_sources} ${CMAKE_CURRENT_SOURCE_DIR}/python/setup.py
            ${CMAKE_CURRENT_SOURCE_DIR}/python/pyproject.toml
            ${PROJECT_SOURCE_DIR}/proto/rendernode/v1/render_node.proto
    COMMENT "Building the Python client into ${CMAKE_BINARY_DIR}/python")
  add_custom_target(python_client ALL DEPENDS ${python_stamp})
else()
  message(STATUS "No ${RENDERNODE_VENV}: the Python client is not built "
                 "(deploy/install-python.sh makes the environment)")
endif()
