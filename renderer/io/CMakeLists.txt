# Everything read from or written to files: scenes, glTF, meshes, textures, images,
# checkpoints, spectra; every read through the job's file gate.
rendernode_folder_library(renderer io
    SOURCES checkpoint.cc file_gate.cc gltf_import.cc image_io.cc material_loader.cc obj_reader.cc
            oiio_module_loader.cc region_merge.cc resource_manager.cc scene_loader.cc
            spectrum_file.cc
    PUBLIC rendernode::renderer_film rendernode::renderer_lights rendernode::renderer_shade
    PRIVATE OpenEXR::OpenEXR PNG::PNG tinyobjloader::tinyobjloader TinyGLTF::TinyGLTF ZLIB::ZLIB
            OpenSSL::Crypto absl::flat_hash_map ${CMAKE_DL_LIBS})
# The loaders share heavy headers (nlohmann::json, OpenEXR, tinygltf): built in batches.
set_target_properties(rendernode_renderer_io PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 4)

# OpenImageIO, for textures and images other than EXR, in a module opened on first use
# (oiio_module.h): a process that never reads one never loads its ~260 libraries.
add_library(rendernode_oiio MODULE oiio_module.cc)
set_target_properties(rendernode_oiio PROPERTIES OUTPUT_NAME rendernode_oiio
                                                 LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
target_include_directories(rendernode_oiio PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(rendernode_oiio PRIVATE rendernode::warnings rendernode::common
                                              OpenImageIO::OpenImageIO
                                              absl::status absl::statusor absl::strings)
add_dependencies(rendernode_renderer_io rendernode_oiio)
target_compile_definitions(rendernode_renderer_io PRIVATE
    RENDERNODE_OIIO_MODULE_BUILD_PATH="$<TARGET_FILE:rendernode_oiio>")
