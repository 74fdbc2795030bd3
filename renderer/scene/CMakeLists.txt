# What is rendered: scene data, render settings, generated primitives, textures.
rendernode_folder_library(renderer scene
    SOURCES mip_texture.cc primitives.cc scene.cc
    PUBLIC rendernode::renderer_camera rendernode::renderer_core
    PRIVATE TBB::tbb)
