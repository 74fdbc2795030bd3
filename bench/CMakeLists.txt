# Benchmarks print tables; they are programs, never timed tests.
add_executable(render_bench render_bench.cc)
target_compile_definitions(render_bench PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(render_bench PRIVATE rendernode::renderer rendernode::warnings)

add_executable(estimator_agreement estimator_agreement.cc)
target_compile_definitions(estimator_agreement PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(estimator_agreement PRIVATE rendernode::renderer rendernode::warnings)

add_executable(load_balance load_balance.cc)
target_compile_definitions(load_balance PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(load_balance PRIVATE rendernode::renderer rendernode::warnings)

add_executable(rpc_load rpc_load.cc)
target_compile_definitions(rpc_load PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(rpc_load PRIVATE rendernode::server rendernode::warnings)

add_executable(bvh_reuse bvh_reuse.cc)
target_compile_definitions(bvh_reuse PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(bvh_reuse PRIVATE rendernode::renderer rendernode::warnings absl::strings)

add_executable(shade_tree shade_tree.cc)
target_compile_definitions(shade_tree PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(shade_tree PRIVATE rendernode::renderer rendernode::warnings absl::strings)

add_executable(techniques techniques.cc)
target_compile_definitions(techniques PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(techniques PRIVATE rendernode::renderer rendernode::warnings)

add_executable(deadline deadline.cc)
target_compile_definitions(deadline PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(deadline PRIVATE rendernode::server rendernode::warnings absl::strings)

add_executable(cold_probe cold_probe.cc)
target_compile_definitions(cold_probe PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(cold_probe PRIVATE rendernode::server_prediction rendernode::renderer_glraster
                                         rendernode::warnings)

add_executable(adaptive adaptive.cc)
target_compile_definitions(adaptive PRIVATE RENDERNODE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(adaptive PRIVATE rendernode::renderer rendernode::warnings)
