#The raster technique's rasteriser on OpenGL (OSMesa). Linked only by hosts that hand it to
#the renderer(RendererOptions::raster_device) : the others do not load OpenGL.
rendernode_folder_library(renderer glraster SOURCES gl_raster_device.cc PUBLIC
                              rendernode::renderer_techniques PRIVATE
                                  rendernode::renderer_gl PkgConfig::OSMESA)
