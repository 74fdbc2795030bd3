# One frame end to end: tile planning, the session kept across frames, the sample loop, AOVs.
rendernode_folder_library(renderer frame
    SOURCES adaptive_sampling.cc aov.cc cost_partition.cc frame_loop.cc frame_memory.cc frame_session.cc renderer.cc
            technique_mix.cc
            tile_plan.cc
    PUBLIC rendernode::renderer_techniques
    PRIVATE TBB::tbb)
