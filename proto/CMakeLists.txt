# One proto library that core (model files), server and client link.
set(PROTO_SRCS)
set(PROTO_HDRS)
set(GRPC_SRCS)
set(GRPC_HDRS)
set(NATMO_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR})
function(natmo_proto name with_grpc)
  get_filename_component(dir ${name} DIRECTORY)
  if(NOT dir)
    set(name natmo/v1/${name})
  endif()
  get_filename_component(base ${name} NAME)
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/${name}.proto)
  set(out_cc ${NATMO_PROTO_OUT}/${name}.pb.cc)
  set(out_h ${NATMO_PROTO_OUT}/${name}.pb.h)
  set(outputs ${out_cc} ${out_h})
  set(args --cpp_out=${NATMO_PROTO_OUT})
  if(with_grpc)
    list(APPEND outputs ${NATMO_PROTO_OUT}/${name}.grpc.pb.cc ${NATMO_PROTO_OUT}/${name}.grpc.pb.h)
    list(APPEND args --grpc_out=${NATMO_PROTO_OUT} --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN})
  endif()
  add_custom_command(OUTPUT ${outputs}
    COMMAND protobuf::protoc ARGS -I${CMAKE_CURRENT_SOURCE_DIR} ${args} ${src}
    DEPENDS ${src} protobuf::protoc
    COMMENT "protoc ${name}.proto")
  set(NATMO_GEN_${base} ${outputs} PARENT_SCOPE)
endfunction()

natmo_proto(model_bundle OFF)
add_library(natmo_bundle_proto ${NATMO_GEN_model_bundle})
target_include_directories(natmo_bundle_proto PUBLIC ${NATMO_PROTO_OUT})
target_link_libraries(natmo_bundle_proto PUBLIC protobuf::libprotobuf)

natmo_proto(naturalness ON)
natmo_proto(grpc/health/v1/health ON)
add_library(natmo_grpc_proto ${NATMO_GEN_naturalness} ${NATMO_GEN_health})
target_include_directories(natmo_grpc_proto PUBLIC ${NATMO_PROTO_OUT})
target_link_libraries(natmo_grpc_proto PUBLIC natmo_bundle_proto protobuf::libprotobuf PkgConfig::GRPCPP)
# Generated files define the same file-local tables: never in one unity TU.
set_target_properties(natmo_bundle_proto natmo_grpc_proto PROPERTIES UNITY_BUILD OFF)

# Python client stubs, generated at build time with Debian's grpc_python_plugin.
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(GRPC_PYTHON_PLUGIN)
  set(PY_OUT ${PROJECT_BINARY_DIR}/python)
  add_custom_command(
    OUTPUT ${PY_OUT}/natmo/v1/naturalness_pb2.py ${PY_OUT}/natmo/v1/naturalness_pb2_grpc.py
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PY_OUT}
    COMMAND protobuf::protoc -I${CMAKE_CURRENT_SOURCE_DIR} --python_out=${PY_OUT} --grpc_out=${PY_OUT}
            --plugin=protoc-gen-grpc=${GRPC_PYTHON_PLUGIN}
            ${CMAKE_CURRENT_SOURCE_DIR}/natmo/v1/naturalness.proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/natmo/v1/naturalness.proto
    COMMENT "Python gRPC stubs")
  add_custom_target(natmo_python_stubs ALL DEPENDS ${PY_OUT}/natmo/v1/naturalness_pb2_grpc.py)
endif()
