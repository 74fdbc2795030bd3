# What is rendered: scene data, render settings, generated primitives, textures.
rendernode_renderer_library(scene
    SOURCES mip_texture.cc primitives.cc scene.cc
    PUBLIC rendernode::renderer_camera rendernode::renderer_core
    PRIVATE OpenImageIO::OpenImageIO TBB::tbb)
