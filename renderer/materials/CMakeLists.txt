# BSDFs and material evaluation at a surface point.
rendernode_folder_library(renderer materials
    SOURCES bsdf.cc surface_shading.cc
    PUBLIC rendernode::renderer_film rendernode::renderer_geometry rendernode::renderer_shade)
