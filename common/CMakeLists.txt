# Header-only helpers shared by every module (status macros).
add_library(rendernode_common INTERFACE)
add_library(rendernode::common ALIAS rendernode_common)
target_include_directories(rendernode_common INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(rendernode_common INTERFACE absl::status absl::statusor)
