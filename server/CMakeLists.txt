# rendernoded: the gRPC service (thin adapter), the job manager (domain core) and wiring.
add_library(rendernode_server
    auth.cc
    bundle_store.cc
    config_file.cc
    cost_estimator.cc
    daemon.cc
    host_info.cc
    job_manager.cc
    logging.cc
    metrics.cc
    node_config.cc
    output_dir.cc
    path_policy.cc
    render_node_service.cc)
add_library(rendernode::server ALIAS rendernode_server)
target_include_directories(rendernode_server PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(rendernode_server PRIVATE RENDERNODE_VERSION="${PROJECT_VERSION}")
target_link_libraries(rendernode_server
    PUBLIC rendernode::proto rendernode::db rendernode::renderer spdlog::spdlog
    PRIVATE rendernode::warnings gRPC::grpc++_reflection absl::strings absl::str_format ZLIB::ZLIB
            tomlplusplus::tomlplusplus PkgConfig::LIBZIP OpenSSL::Crypto prometheus-cpp::pull)

add_executable(rendernoded main.cc)
target_link_libraries(rendernoded PRIVATE rendernode::server rendernode::warnings CLI11::CLI11)
