# rendernoded, one target per folder, layered:
#   node <- bundles <- prediction <- jobs <- idle <- api <- app
# node: configuration, capacity, host facts, logs; bundles: what jobs may read and write
# (bundles, path policy, output directories); prediction: the cost estimator; jobs: the
# scheduler and the frame pipeline; idle: idle-time trials and decisions; api: the gRPC service, authentication, metrics; app: the
# composition root (daemon.cc), the config file and main().

rendernode_folder_library(server node
    SOURCES node/host_info.cc node/logging.cc node/node_capacity.cc node/node_config.cc
    PUBLIC spdlog::spdlog)
rendernode_folder_library(server bundles
    SOURCES bundles/bundle_store.cc bundles/output_dir.cc bundles/path_policy.cc
    PUBLIC rendernode::server_node
    PRIVATE PkgConfig::LIBZIP OpenSSL::Crypto)
rendernode_folder_library(server prediction
    SOURCES prediction/cost_estimator.cc prediction/frame_aovs.cc prediction/probe.cc
            prediction/technique_costs.cc
    PUBLIC rendernode::server_bundles rendernode::db rendernode::renderer
    PRIVATE ZLIB::ZLIB)
rendernode_folder_library(server jobs
    SOURCES jobs/deadline.cc jobs/decisions.cc jobs/frame_pipeline.cc jobs/job_manager.cc
            jobs/job_validator.cc jobs/scene_hashes.cc
    PUBLIC rendernode::server_prediction)
# The scheduler's units share their heavy headers (the renderer's, the store's): one unit.
set_target_properties(rendernode_server_jobs PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
rendernode_folder_library(server idle
    SOURCES idle/idle_tester.cc idle/image_metrics.cc idle/sample_search.cc
    PUBLIC rendernode::server_jobs
    PRIVATE opencv_core opencv_quality TBB::tbb)
rendernode_folder_library(server api
    SOURCES api/auth.cc api/health_service.cc api/idle_service.cc api/metrics.cc
            api/render_node_service.cc
    PUBLIC rendernode::server_idle rendernode::proto
    PRIVATE OpenSSL::Crypto prometheus-cpp::pull)
rendernode_folder_library(server app
    SOURCES app/config_file.cc app/daemon.cc
    PUBLIC rendernode::server_api
    PRIVATE gRPC::grpc++_reflection tomlplusplus::tomlplusplus)
target_compile_definitions(rendernode_server_api PRIVATE RENDERNODE_VERSION="${PROJECT_VERSION}")

# The whole service, for the daemon, its tests and benchmarks.
add_library(rendernode_server INTERFACE)
add_library(rendernode::server ALIAS rendernode_server)
target_link_libraries(rendernode_server INTERFACE rendernode::server_app)

add_executable(rendernoded app/main.cc)
target_link_libraries(rendernoded PRIVATE rendernode::server rendernode::warnings CLI11::CLI11)
target_compile_definitions(rendernoded PRIVATE RENDERNODE_VERSION="${PROJECT_VERSION}")
