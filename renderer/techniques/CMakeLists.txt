# Rendering techniques behind one interface, created by name from the registry.
rendernode_renderer_library(techniques
    SOURCES technique_registry.cc path/path_tracer.cc
    PUBLIC rendernode::renderer_lights rendernode::renderer_materials)
