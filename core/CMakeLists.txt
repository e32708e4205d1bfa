# natmo's core, split the way STYLE.md asks:
#   natmo_runtime  - everything the daemon needs: motion I/O, features, model scoring,
#                    ensembles, model-file reading. Never links training code.
#   natmo_offline  - training, checkpoints, evaluation; links natmo_runtime.
natmo_embed_files(${CMAKE_CURRENT_BINARY_DIR}/embedded_profiles.cc EmbeddedProfiles
  ${PROJECT_SOURCE_DIR}/profiles/cmu-asf.json
  ${PROJECT_SOURCE_DIR}/profiles/cmu-bvh.json
  ${PROJECT_SOURCE_DIR}/profiles/bandai-namco.json)

add_library(natmo_runtime
  common/status.cc
  common/rotation.cc
  common/text_scanner.cc
  common/utf8.cc
  common/file_util.cc
  common/fork_join.cc
  common/clamped_exp.cc
  motion/motion.cc
  motion/bvh.cc
  motion/asf_amc.cc
  motion/profile.cc
  motion/resample.cc
  motion/motion_file.cc
  motion/reader.cc
  motion/scene_motion.cc
  motion/gltf_reader.cc
  motion/tinygltf_impl.cc
  motion/assimp_reader.cc
  motion/npy.cc
  motion/npz_reader.cc
  motion/transition.cc
  retarget/canonical_body.cc
  retarget/joint_mapping.cc
  retarget/retarget.cc
  features/features.cc
  features/groups.cc
  features/tempo.cc
  features/coordination.cc
  features/burst.cc
  features/pop.cc
  models/model.cc
  models/gaussian.cc
  models/param_checks.cc
  models/pca.cc
  models/naive_bayes.cc
  models/mixture.cc
  models/hmm.cc
  models/slds.cc
  ensemble/ensemble.cc
  ensemble/clip_scoring.cc
  bundle/bundle_io.cc
  ${CMAKE_CURRENT_BINARY_DIR}/embedded_profiles.cc
)
target_include_directories(natmo_runtime PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(natmo_runtime PUBLIC Eigen3::Eigen fmt::fmt spdlog::spdlog natmo_bundle_proto Threads::Threads
  PRIVATE nlohmann_json::nlohmann_json OpenSSL::Crypto assimp::assimp PkgConfig::LIBZIP)
natmo_warnings(natmo_runtime)

add_library(natmo_offline
  eval/foreign_rig.cc
  eval/roc.cc
  eval/testset.cc
  train/fit_common.cc
  train/fit_pca_nb.cc
  train/fit_mixture.cc
  train/fit_hmm.cc
  train/fit_slds.cc
  train/fit_tempo.cc
  train/fit_coordination.cc
  train/trainer.cc
)
target_link_libraries(natmo_offline PUBLIC natmo_runtime Threads::Threads PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(natmo_offline PRIVATE NATMO_VERSION="${PROJECT_VERSION}")
natmo_warnings(natmo_offline)

# tinygltf's implementation is third-party code: its warnings are not natmo's.
set_source_files_properties(motion/tinygltf_impl.cc PROPERTIES COMPILE_OPTIONS "-w")

# Never a unity build (CMakeLists.txt): compiled together, the numeric sources inline
# into each other differently and training's last bits (and the default model's bytes) move.
set_target_properties(natmo_runtime natmo_offline PROPERTIES UNITY_BUILD OFF)
