# The camera model: poses, rays (pinhole, thin lens, realistic lens) and GL projections.
rendernode_folder_library(renderer camera
    SOURCES camera.cc realistic_lens.cc
    PUBLIC rendernode::renderer_core)
