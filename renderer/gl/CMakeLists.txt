# An offscreen OpenGL 4.5 context through OSMesa (llvmpipe): the rasteriser's device.
rendernode_folder_library(renderer gl SOURCES gl_context.cc PRIVATE PkgConfig::OSMESA)
