# NATMO_GLUE_OPT (top-level CMakeLists.txt): comes after the build type's flag, so it wins.
if(NATMO_GLUE_OPT)
  add_compile_options(${NATMO_GLUE_OPT})
endif()

# C++ client library (links the runtime core for file helpers, never training code).
add_library(natmo_client lib/natmo_client.cc)
target_link_libraries(natmo_client PUBLIC natmo_runtime natmo_grpc_proto)
natmo_warnings(natmo_client)

# HTML clip reports (issue 8): three.js and Chart.js come from Debian's libjs-three and
# libjs-chart.js and are compiled in, so every page is self-contained and works offline.
set(NATMO_JS_DIR /usr/share/javascript CACHE PATH "Where Debian's libjs-* packages install")
set(NATMO_REPORT_ASSETS
  ${NATMO_JS_DIR}/three/three.min.js
  ${NATMO_JS_DIR}/three/examples/js/controls/OrbitControls.js
  ${NATMO_JS_DIR}/chart.js/chart.min.js
  ${CMAKE_CURRENT_SOURCE_DIR}/report/page/clip.html
  ${CMAKE_CURRENT_SOURCE_DIR}/report/page/clip.js
  ${CMAKE_CURRENT_SOURCE_DIR}/report/page/index.html)
foreach(asset IN LISTS NATMO_REPORT_ASSETS)
  if(NOT EXISTS ${asset})
    message(FATAL_ERROR "${asset} is missing: apt-get install libjs-three libjs-chart.js (scripts/install-deps)")
  endif()
endforeach()
natmo_embed_files(${CMAKE_CURRENT_BINARY_DIR}/embedded_report_assets.cc EmbeddedReportAssets ${NATMO_REPORT_ASSETS})
add_library(natmo_report report/clip_report.cc ${CMAKE_CURRENT_BINARY_DIR}/embedded_report_assets.cc)
target_link_libraries(natmo_report PUBLIC natmo_runtime natmo_grpc_proto PRIVATE nlohmann_json::nlohmann_json OpenSSL::Crypto ZLIB::ZLIB)
natmo_warnings(natmo_report)

add_executable(natmo cli/natmo_main.cc cli/inspect_command.cc cli/remote.cc cli/remote_commands.cc cli/report_command.cc cli/bench_load_command.cc cli/bench_hostile_command.cc cli/rig_profile_command.cc)
target_link_libraries(natmo PRIVATE natmo_client natmo_service natmo_report CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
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
target_link_libraries(natmo-eval PRIVATE natmo_offline natmo_report natmo_service CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
target_compile_definitions(natmo-eval PRIVATE NATMO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
natmo_warnings(natmo-eval)

# The Blender add-on as the zip Blender's Preferences > Add-ons > Install takes.
add_custom_command(OUTPUT ${PROJECT_BINARY_DIR}/natmo_blender.zip
  COMMAND ${CMAKE_COMMAND} -E tar cf ${PROJECT_BINARY_DIR}/natmo_blender.zip --format=zip natmo_blender
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/blender
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/blender/natmo_blender/__init__.py ${CMAKE_CURRENT_SOURCE_DIR}/blender/natmo_blender/scoring.py
  COMMENT "Blender add-on zip")
add_custom_target(natmo_blender_zip ALL DEPENDS ${PROJECT_BINARY_DIR}/natmo_blender.zip)
