# The renderer library: scene, integrator, outputs. No gRPC and no SQLite in here.
add_library(rendernode_renderer
    bsdf.cc
    checkpoint.cc
    content_hash.cc
    cost_model.cc
    cost_partition.cc
    embree_scene.cc
    environment_map.cc
    file_gate.cc
    gl_context.cc
    gltf_import.cc
    image_io.cc
    json_text.cc
    lights.cc
    math.cc
    mip_texture.cc
    path_tracer.cc
    performance_blend.cc
    performance_image.cc
    performance_warp.cc
    optical_flow.cc
    primitives.cc
    raster_counter.cc
    realistic_lens.cc
    renderer.cc
    resource_manager.cc
    sampling.cc
    shade_emit.cc
    shade_glsl.cc
    shade_material.cc
    shade_native.cc
    shade_tree.cc
    shade_vm.cc
    scene.cc
    scene_loader.cc
    spectrum.cc)
add_library(rendernode::renderer ALIAS rendernode_renderer)
target_include_directories(rendernode_renderer PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rendernode_renderer
    PUBLIC rendernode::common absl::status absl::statusor
    PRIVATE rendernode::warnings embree TBB::tbb OpenImageIO::OpenImageIO
            tinyobjloader::tinyobjloader TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json OpenSSL::Crypto
            absl::strings absl::str_format PkgConfig::OSMESA ZLIB::ZLIB
            opencv_core opencv_imgproc opencv_video ${CMAKE_DL_LIBS})
