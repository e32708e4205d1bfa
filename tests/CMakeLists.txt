# NATMO_GLUE_OPT (top-level CMakeLists.txt): comes after the build type's flag, so it wins.
if(NATMO_GLUE_OPT)
  add_compile_options(${NATMO_GLUE_OPT})
endif()

find_package(GTest REQUIRED)
include(GoogleTest)

# Real data lives beside the repository (../shared/data); tests that need it skip with a
# message when it is absent.
set(NATMO_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Shared motion-capture data")

# natmo_test(NAME SOURCES... [LIBS ...]) - one executable per unit, registered with ctest.
function(natmo_test name)
  cmake_parse_arguments(T "" "" "LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE natmo_runtime GTest::gtest GTest::gmock GTest::gtest_main ${T_LIBS})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    NATMO_SHARED_DATA_DIR="${NATMO_SHARED_DATA_DIR}"
    NATMO_BINARY_DIR="${PROJECT_BINARY_DIR}"
    NATMO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  natmo_warnings(${name})
  if(NATMO_TEST_OPT)
    target_compile_options(${name} PRIVATE ${NATMO_TEST_OPT})
  endif()
  # One label joined by '-' ("real_data-slow"): gtest_discover_tests hands a list on as
  # "LABELS a b" and b is read as a property name. ctest -L/-LE take regular expressions,
  # so -L real_data and -LE slow both still match it.
  list(JOIN T_LABELS "-" labels)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${labels}")
endfunction()

natmo_test(rotation_test common/rotation_test.cc)
natmo_test(text_scanner_test common/text_scanner_test.cc)
natmo_test(utf8_test common/utf8_test.cc)
natmo_test(chunked_rows_test common/chunked_rows_test.cc)
natmo_test(fork_join_test common/fork_join_test.cc)
natmo_test(clamped_exp_test common/clamped_exp_test.cc)
natmo_test(bvh_test motion/bvh_test.cc)
natmo_test(asf_amc_test motion/asf_amc_test.cc)
natmo_test(profile_test motion/profile_test.cc)
natmo_test(resample_test motion/resample_test.cc)
natmo_test(real_data_test motion/real_data_test.cc LABELS real_data)
natmo_test(scene_readers_test motion/scene_readers_test.cc LIBS PkgConfig::LIBZIP nlohmann_json::nlohmann_json)
natmo_test(exporter_roundtrip_test motion/exporter_roundtrip_test.cc LABELS "real_data;blender")
natmo_test(real_world_files_test motion/real_world_files_test.cc LABELS real_data)
natmo_test(scene_precision_test motion/scene_precision_test.cc LIBS PkgConfig::LIBZIP nlohmann_json::nlohmann_json LABELS real_data)
natmo_test(features_test features/features_test.cc)
natmo_test(retarget_test retarget/retarget_test.cc LIBS natmo_offline)
natmo_test(foreign_rig_test retarget/foreign_rig_test.cc LIBS natmo_offline LABELS real_data)
natmo_test(tempo_test features/tempo_test.cc LIBS natmo_offline)
natmo_test(burst_test features/burst_test.cc LIBS natmo_offline)
natmo_test(pop_test features/pop_test.cc LIBS natmo_offline)
natmo_test(coordination_test features/coordination_test.cc LIBS natmo_offline)
natmo_test(cli_inspect_test client/cli_inspect_test.cc)
add_dependencies(cli_inspect_test natmo)
natmo_test(models_test models/models_test.cc LIBS natmo_offline)
natmo_test(bundle_test bundle/bundle_test.cc LIBS natmo_offline)
natmo_test(stream_batch_test ensemble/stream_batch_test.cc LIBS natmo_offline)
natmo_test(dip_test ensemble/dip_test.cc LIBS natmo_offline)
natmo_test(splice_test ensemble/splice_test.cc LIBS natmo_offline)
natmo_test(dynamics_test ensemble/dynamics_test.cc LIBS natmo_offline)
natmo_test(pop_verdict_test ensemble/pop_verdict_test.cc LIBS natmo_offline)
natmo_test(trainer_test train/trainer_test.cc LIBS natmo_offline)
natmo_test(calibration_holdout_test train/calibration_holdout_test.cc LIBS natmo_offline LABELS slow)
natmo_test(roc_test eval/roc_test.cc LIBS natmo_offline)
natmo_test(testset_test eval/testset_test.cc LIBS natmo_offline)
natmo_test(eval_cli_test eval/eval_cli_test.cc)
add_dependencies(eval_cli_test natmo-train natmo-testset natmo-eval)
natmo_test(server_test server/server_test.cc LIBS natmo_offline natmo_client)
add_dependencies(server_test natmo-server natmo)
natmo_test(heap_reserve_test server/heap_reserve_test.cc LIBS natmo_service)
natmo_test(idle_streams_test server/idle_streams_test.cc LIBS natmo_service)
natmo_test(client_error_log_test server/client_error_log_test.cc LIBS natmo_service)
natmo_test(resource_limits_test server/resource_limits_test.cc LIBS natmo_offline natmo_client LABELS slow)
add_dependencies(resource_limits_test natmo-server natmo-train)
natmo_test(cmu_training_test train/cmu_training_test.cc LIBS natmo_offline LABELS "real_data;slow")

# libFuzzer targets (clang only): scripts/fuzz builds them in their own tree and runs
# each for a bounded time.
if(NATMO_BUILD_FUZZERS)
  foreach(f fuzz_bvh fuzz_asf_amc fuzz_profile fuzz_bundle fuzz_request fuzz_mapping fuzz_scene)
    add_executable(${f} fuzz/${f}.cc)
    target_link_libraries(${f} PRIVATE natmo_runtime)
    target_compile_options(${f} PRIVATE -fsanitize=fuzzer)
    target_link_options(${f} PRIVATE -fsanitize=fuzzer)
  endforeach()
  # The model-file and request fuzzers train their tiny models on the tests' synthetic
  # clips (tests/fuzz/fuzz_util.h); the request fuzzer runs the daemon's conversions.
  foreach(f fuzz_bundle fuzz_request fuzz_mapping fuzz_scene)
    target_link_libraries(${f} PRIVATE natmo_offline)
    target_include_directories(${f} PRIVATE ${PROJECT_SOURCE_DIR})
    target_compile_definitions(${f} PRIVATE NATMO_SHARED_DATA_DIR="${NATMO_SHARED_DATA_DIR}"
                               NATMO_BINARY_DIR="${PROJECT_BINARY_DIR}" NATMO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endforeach()
  target_link_libraries(fuzz_request PRIVATE natmo_service natmo_client)
  # Its seed writers (tests/motion/scene_fixtures.h: libzip, JSON, gtest assertions).
  target_link_libraries(fuzz_scene PRIVATE PkgConfig::LIBZIP nlohmann_json::nlohmann_json GTest::gtest)
endif()

# Deployment files, checked against the real binaries (Python: Debian's python3-yaml).
add_test(NAME deploy_manifests
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/deploy_test.py ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR} ${PROJECT_VERSION})
set_tests_properties(deploy_manifests PROPERTIES LABELS deploy)
natmo_test(distributed_training_test train/distributed_training_test.cc LIBS natmo_offline)
add_dependencies(distributed_training_test natmo-train natmo)
natmo_test(crash_safety_test train/crash_safety_test.cc LIBS natmo_offline LABELS slow)
add_dependencies(crash_safety_test natmo-train)

if(NATMO_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(natmo_bench bench/natmo_bench.cc)
  # scene_fixtures.h (the npz writer) uses libzip and gtest assertions.
  target_link_libraries(natmo_bench PRIVATE natmo_offline benchmark::benchmark GTest::gtest PkgConfig::LIBZIP)
  target_include_directories(natmo_bench PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(natmo_bench PRIVATE NATMO_SHARED_DATA_DIR="${NATMO_SHARED_DATA_DIR}"
    NATMO_BINARY_DIR="${PROJECT_BINARY_DIR}" NATMO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # natmo's half of scripts/bench-peers (pomegranate / scikit-learn side by side).
  add_executable(natmo_peer_bench bench/peer_bench.cc)
  target_link_libraries(natmo_peer_bench PRIVATE natmo_offline CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
  target_include_directories(natmo_peer_bench PRIVATE ${PROJECT_SOURCE_DIR})
endif()
# The Python package (client/python): installed offline into a fresh venv, pytest against
# a real daemon (Debian's python3-venv and python3-pytest).
# Reliability (issue 30), short versions of what docs/RELIABILITY.md reports: hostile clients
# beside well-behaved streams, and a one-minute soak that fails on growth. Alone (RUN_SERIAL):
# they measure the daemon, not the other tests.
add_test(NAME reliability_hostile_clients
         COMMAND ${PROJECT_SOURCE_DIR}/scripts/hostile-clients --build ${PROJECT_BINARY_DIR} --seconds 10 --streams 100
                 --hostile-clients 100 --idle-seconds 3 --handshake-seconds 3 --max-message-mb 16 --max-queued-answers 16
                 --out ${PROJECT_BINARY_DIR}/reliability/hostile
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME reliability_soak
         COMMAND ${PROJECT_SOURCE_DIR}/scripts/soak --build ${PROJECT_BINARY_DIR} --seconds 60 --warmup 20 --chunk 20
                 --reload-interval 10 --rss-growth 0.10 --out ${PROJECT_BINARY_DIR}/reliability/soak
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(reliability_hostile_clients reliability_soak PROPERTIES
  LABELS reliability RUN_SERIAL TRUE SKIP_RETURN_CODE 77 TIMEOUT 900)
add_test(NAME python_package COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/client/python_package_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(python_package PROPERTIES LABELS python TIMEOUT 600)
# The Blender add-on (client/blender) in Debian's blender, headless and under Xvfb, against
# a real daemon; exit 77 = SKIPPED without blender, xvfb-run or the shared data.
add_test(NAME blender_addon COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/blender/blender_addon_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(blender_addon PROPERTIES SKIP_RETURN_CODE 77 LABELS "real_data-blender" TIMEOUT 600)
add_test(NAME default_model_reproducible COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/server/default_model_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
set_tests_properties(default_model_reproducible PROPERTIES LABELS "real_data;slow" RUN_SERIAL TRUE)

# HTML reports (issue 8): the page builder on fixtures, and real pages in headless Chromium
# (skipped, exit 77, when Chromium or ../shared/data is absent; .ci/run installs Chromium).
natmo_test(clip_report_test report/clip_report_test.cc LIBS natmo_offline natmo_report natmo_service OpenSSL::Crypto ZLIB::ZLIB)
# The second test-set generator (scripts/testset2: Python, numpy, SciPy; issue 29) on real clips.
add_test(NAME testset2_generator COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/eval/testset2_test.py
  ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
set_tests_properties(testset2_generator PROPERTIES SKIP_RETURN_CODE 77 LABELS real_data TIMEOUT 300)
# The localization hit rates (scripts/localization; issue 29) on files the test writes.
add_test(NAME localization_hit_rates COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/eval/localization_test.py
         ${PROJECT_SOURCE_DIR})
set_tests_properties(localization_hit_rates PROPERTIES LABELS python TIMEOUT 60)
add_test(NAME report_browser COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/report/report_browser_test.py
         ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
set_tests_properties(report_browser PROPERTIES SKIP_RETURN_CODE 77 LABELS "real_data;browser")
