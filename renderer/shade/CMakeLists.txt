# Shade trees: the graph compiler and its backends (bytecode VM, native C, GLSL).
rendernode_renderer_library(shade
    SOURCES shade_material.cc shade_tree.cc
            backends/emit.cc backends/glsl.cc backends/native.cc backends/vm.cc
    PUBLIC rendernode::renderer_scene
    PRIVATE rendernode::renderer_gl ${CMAKE_DL_LIBS})
