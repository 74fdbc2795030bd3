# The renderer library: one target per folder, layered so that the linker enforces the
# architecture (docs/architecture.md). No gRPC, no protobuf, no SQLite anywhere in here.
#
#   core <- camera <- scene <- {geometry, lights, shade, film} <- materials <- techniques
#   <- frame;  io (loading) and cost (prediction) sit beside frame; gl is the OSMesa device;
#   glraster is the raster technique's rasteriser on it, handed to the renderer by hosts.
#
# rendernode::renderer is the whole library for hosts (daemon, CLI, tests, benchmarks).
# The layering is also checked include by include (deploy/check_layering.py).

add_subdirectory(core)
add_subdirectory(gl)
add_subdirectory(camera)
add_subdirectory(scene)
add_subdirectory(geometry)
add_subdirectory(lights)
add_subdirectory(shade)
add_subdirectory(film)
add_subdirectory(materials)
add_subdirectory(io)
add_subdirectory(techniques)
add_subdirectory(frame)
add_subdirectory(cost)
add_subdirectory(glraster)

add_library(rendernode_renderer INTERFACE)
add_library(rendernode::renderer ALIAS rendernode_renderer)
target_link_libraries(rendernode_renderer INTERFACE
    rendernode::renderer_core rendernode::renderer_camera rendernode::renderer_scene
    rendernode::renderer_geometry rendernode::renderer_lights rendernode::renderer_shade
    rendernode::renderer_film rendernode::renderer_materials rendernode::renderer_io
    rendernode::renderer_techniques rendernode::renderer_frame rendernode::renderer_cost
    rendernode::renderer_gl rendernode::renderer_glraster)
