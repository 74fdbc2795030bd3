# Shade trees: the graph compiler and its backends (bytecode VM, native C, GLSL).
rendernode_folder_library(renderer shade
    SOURCES dead_code.cc graph_vocabulary.cc printer.cc shade_material.cc shade_tree.cc
            static_cost.cc
            backends/emit.cc backends/glsl.cc backends/native.cc backends/vm.cc
    PUBLIC rendernode::renderer_scene
    PRIVATE rendernode::renderer_gl ${CMAKE_DL_LIBS})
