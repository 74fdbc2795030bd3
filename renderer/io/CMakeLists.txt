# Everything read from or written to files: scenes, glTF, meshes, textures, images,
# checkpoints, spectra; every read through the job's file gate.
rendernode_folder_library(renderer io
    SOURCES checkpoint.cc file_gate.cc gltf_import.cc image_io.cc material_loader.cc
            region_merge.cc resource_manager.cc scene_loader.cc spectrum_file.cc
    PUBLIC rendernode::renderer_film rendernode::renderer_lights rendernode::renderer_shade
    PRIVATE OpenImageIO::OpenImageIO tinyobjloader::tinyobjloader TinyGLTF::TinyGLTF ZLIB::ZLIB
            OpenSSL::Crypto)
# The loaders share heavy headers (nlohmann::json, OpenImageIO, tinygltf): built in batches.
set_target_properties(rendernode_renderer_io PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 4)
