# Lights: sampling, environment maps, mesh emitters and the per-frame light set.
rendernode_folder_library(renderer lights
    SOURCES environment_map.cc light_set.cc lights.cc
    PUBLIC rendernode::renderer_scene)
