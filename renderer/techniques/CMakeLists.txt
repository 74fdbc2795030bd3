# Rendering techniques behind one interface, created by name from the registry.
rendernode_folder_library(renderer techniques
    SOURCES technique_registry.cc media.cc path/path_tracer.cc vpl/vpl.cc
            irradiance_cache/irradiance_cache.cc irradiance_cache/irradiance_records.cc
            raster/raster.cc vrl/vrl.cc
    PUBLIC rendernode::renderer_lights rendernode::renderer_materials
    PRIVATE TBB::tbb)
