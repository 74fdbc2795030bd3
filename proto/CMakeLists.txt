# Generated protobuf + gRPC code for the public API, as its own library (gRPC route_guide style).
set(proto_dir ${CMAKE_CURRENT_SOURCE_DIR})
set(gen_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${gen_dir}/rendernode/v1)

set(proto_file ${proto_dir}/rendernode/v1/render_node.proto)
set(gen_srcs
    ${gen_dir}/rendernode/v1/render_node.pb.cc
    ${gen_dir}/rendernode/v1/render_node.pb.h
    ${gen_dir}/rendernode/v1/render_node.grpc.pb.cc
    ${gen_dir}/rendernode/v1/render_node.grpc.pb.h)

add_custom_command(
  OUTPUT ${gen_srcs}
  COMMAND protobuf::protoc ARGS --proto_path=${proto_dir} --cpp_out=${gen_dir}
          --grpc_out=${gen_dir} --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
          ${proto_file}
  DEPENDS ${proto_file}
  COMMENT "Generating C++ code for rendernode/v1/render_node.proto")

add_library(rendernode_proto ${gen_srcs})
add_library(rendernode::proto ALIAS rendernode_proto)
target_include_directories(rendernode_proto PUBLIC ${gen_dir})
target_link_libraries(rendernode_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
