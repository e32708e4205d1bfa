add_executable(natmo cli/natmo_main.cc cli/inspect_command.cc)
target_link_libraries(natmo PRIVATE natmo_runtime CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
natmo_warnings(natmo)

add_executable(natmo-train tools/natmo_train.cc)
target_link_libraries(natmo-train PRIVATE natmo_offline CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
natmo_warnings(natmo-train)
