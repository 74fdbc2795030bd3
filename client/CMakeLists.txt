# The rendernode CLI: shared pieces (connection, printing, uploads, local rendering) and one
# file per command under commands/. Local rendering lives in its own translation unit, away
# from the protobuf headers (they must not follow OpenImageIO's in one unit).
add_library(rendernode_client
    bundle_upload.cc cli.cc local_render.cc
    commands/command.cc commands/constants.cc commands/estimate.cc commands/fetch.cc commands/idle.cc
    commands/job.cc commands/jobs.cc commands/node_control.cc commands/performance_image.cc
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
