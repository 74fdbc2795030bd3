# What a frame produces: images, accumulation, the performance image, the pixel filter.
rendernode_renderer_library(film
    SOURCES performance_image.cc pixel_filter.cc
    PUBLIC rendernode::renderer_scene)
