# The rendernode CLI. Local rendering lives in its own translation unit, away from the
# protobuf headers (they must not follow OpenImageIO's in one unit).
add_library(rendernode_client bundle_upload.cc cli.cc local_render.cc)
add_library(rendernode::client ALIAS rendernode_client)
target_include_directories(rendernode_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rendernode_client
    PUBLIC rendernode::proto
    PRIVATE rendernode::renderer rendernode::warnings absl::str_format PkgConfig::LIBZIP)

add_executable(rendernode main.cc)
target_link_libraries(rendernode PRIVATE rendernode::client rendernode::warnings CLI11::CLI11)
