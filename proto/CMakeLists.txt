# One proto library that core (model files), server and client link.
set(PROTO_SRCS)
set(PROTO_HDRS)
set(GRPC_SRCS)
set(GRPC_HDRS)
set(NATMO_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR})
function(natmo_proto name with_grpc)
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/natmo/v1/${name}.proto)
  set(out_cc ${NATMO_PROTO_OUT}/natmo/v1/${name}.pb.cc)
  set(out_h ${NATMO_PROTO_OUT}/natmo/v1/${name}.pb.h)
  set(outputs ${out_cc} ${out_h})
  set(args --cpp_out=${NATMO_PROTO_OUT})
  if(with_grpc)
    list(APPEND outputs ${NATMO_PROTO_OUT}/natmo/v1/${name}.grpc.pb.cc ${NATMO_PROTO_OUT}/natmo/v1/${name}.grpc.pb.h)
    list(APPEND args --grpc_out=${NATMO_PROTO_OUT} --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN})
  endif()
  add_custom_command(OUTPUT ${outputs}
    COMMAND protobuf::protoc ARGS -I${CMAKE_CURRENT_SOURCE_DIR} ${args} ${src}
    DEPENDS ${src} protobuf::protoc
    COMMENT "protoc ${name}.proto")
  set(NATMO_GEN_${name} ${outputs} PARENT_SCOPE)
endfunction()

natmo_proto(model_bundle OFF)
add_library(natmo_bundle_proto ${NATMO_GEN_model_bundle})
target_include_directories(natmo_bundle_proto PUBLIC ${NATMO_PROTO_OUT})
target_link_libraries(natmo_bundle_proto PUBLIC protobuf::libprotobuf)
