# The scene in Embree: instances, refitting and the rebuild policy.
rendernode_folder_library(renderer geometry
    SOURCES embree_scene.cc
    PUBLIC rendernode::renderer_scene
    PRIVATE embree TBB::tbb)
