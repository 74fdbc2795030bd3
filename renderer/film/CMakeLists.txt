# What a frame produces: images, accumulation, the performance image, the pixel filter.
rendernode_folder_library(renderer film
    SOURCES performance_image.cc pixel_filter.cc
    PUBLIC rendernode::renderer_scene)
