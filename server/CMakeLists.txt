# natmo-server links the runtime core only (never natmo_offline: training code stays out
# of the daemon, STYLE.md §1).
find_library(GRPCPP_REFLECTION_LIB grpc++_reflection REQUIRED)
find_package(prometheus-cpp REQUIRED)

# The embedded default model: the CMU HMM ensemble, reproduced by scripts/train-default-model.
set(NATMO_DEFAULT_MODEL ${CMAKE_CURRENT_SOURCE_DIR}/default_model/cmu-hmm-ensemble.natmo)
if(EXISTS ${NATMO_DEFAULT_MODEL})
  natmo_embed_files(${CMAKE_CURRENT_BINARY_DIR}/embedded_model.cc EmbeddedDefaultModel ${NATMO_DEFAULT_MODEL})
else()
  message(WARNING "no default model at ${NATMO_DEFAULT_MODEL}; natmo-server will need --model-dir")
  natmo_embed_files(${CMAKE_CURRENT_BINARY_DIR}/embedded_model.cc EmbeddedDefaultModel)
endif()

add_library(natmo_service
  grpc_status.cc
  model_registry.cc
  conversions.cc
  metrics.cc
  memory_guard.cc
  heap_reserve.cc
  bulk_lane.cc
  client_error_log.cc
  naturalness_service.cc
)
target_link_libraries(natmo_service PUBLIC natmo_runtime natmo_grpc_proto prometheus-cpp::pull spdlog::spdlog)
natmo_warnings(natmo_service)
# Its reactors hold types from its anonymous namespace (-Wsubobject-linkage in a unity TU).
set_source_files_properties(naturalness_service.cc PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)

add_executable(natmo-server server_main.cc ${CMAKE_CURRENT_BINARY_DIR}/embedded_model.cc)
target_link_libraries(natmo-server PRIVATE natmo_service ${GRPCPP_REFLECTION_LIB} CLI11::CLI11)
natmo_warnings(natmo-server)
