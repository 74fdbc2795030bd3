# Predicting what pixels cost: the cold model, fragment counting, PI warp and blend.
rendernode_folder_library(renderer cost
    SOURCES cost_model.cc optical_flow.cc performance_blend.cc performance_warp.cc
            raster_counter.cc
    PUBLIC rendernode::renderer_film rendernode::renderer_shade
    PRIVATE rendernode::renderer_gl embree opencv_core opencv_imgproc opencv_video)
