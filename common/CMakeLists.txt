# Helpers shared by every module: status macros, file descriptors, strict JSON parsing.
add_library(rendernode_common json_text.cc temp_file.cc)
add_library(rendernode::common ALIAS rendernode_common)
target_include_directories(rendernode_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rendernode_common
    PUBLIC absl::status absl::statusor nlohmann_json::nlohmann_json
    PRIVATE rendernode::warnings absl::strings)
# Position-independent: the OpenImageIO module (a shared object) links it too.
set_target_properties(rendernode_common PROPERTIES POSITION_INDEPENDENT_CODE ON)
