# Generated protobuf + gRPC code for the public API, as its own library (gRPC route_guide style).
set(proto_dir ${CMAKE_CURRENT_SOURCE_DIR})
set(gen_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)

# The node's API, and the standard health protocol the daemon implements.
set(gen_srcs)
foreach(proto rendernode/v1/render_node grpc/health/v1/health)
  get_filename_component(proto_subdir ${proto} DIRECTORY)
  file(MAKE_DIRECTORY ${gen_dir}/${proto_subdir})
  set(outputs ${gen_dir}/${proto}.pb.cc ${gen_dir}/${proto}.pb.h ${gen_dir}/${proto}.grpc.pb.cc
              ${gen_dir}/${proto}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND protobuf::protoc ARGS --proto_path=${proto_dir} --cpp_out=${gen_dir}
            --grpc_out=${gen_dir} --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
            ${proto_dir}/${proto}.proto
    DEPENDS ${proto_dir}/${proto}.proto
    COMMENT "Generating C++ code for ${proto}.proto")
  list(APPEND gen_srcs ${outputs})
endforeach()

add_library(rendernode_proto ${gen_srcs})
add_library(rendernode::proto ALIAS rendernode_proto)
target_include_directories(rendernode_proto PUBLIC ${gen_dir})
target_link_libraries(rendernode_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
