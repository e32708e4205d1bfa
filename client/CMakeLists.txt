# C++ client library (links the runtime core for file helpers, never training code).
add_library(natmo_client lib/natmo_client.cc)
target_link_libraries(natmo_client PUBLIC natmo_runtime natmo_grpc_proto)
natmo_warnings(natmo_client)

add_executable(natmo cli/natmo_main.cc cli/inspect_command.cc cli/remote.cc cli/remote_commands.cc)
target_link_libraries(natmo PRIVATE natmo_client natmo_service CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
natmo_warnings(natmo)

add_executable(natmo-train tools/natmo_train.cc)
target_link_libraries(natmo-train PRIVATE natmo_offline CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
natmo_warnings(natmo-train)

# Example: a motion-graph builder ranking candidate transitions through the daemon.
add_executable(natmo-example-motion-graph examples/motion_graph_ranking.cc)
target_link_libraries(natmo-example-motion-graph PRIVATE natmo_client)
natmo_warnings(natmo-example-motion-graph)

add_executable(natmo-testset tools/natmo_testset.cc)
target_link_libraries(natmo-testset PRIVATE natmo_offline CLI11::CLI11 spdlog::spdlog)
natmo_warnings(natmo-testset)

add_executable(natmo-eval tools/natmo_eval.cc)
target_link_libraries(natmo-eval PRIVATE natmo_offline CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
target_compile_definitions(natmo-eval PRIVATE NATMO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
natmo_warnings(natmo-eval)
