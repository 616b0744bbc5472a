# gaga_core: the science. Depends on abseil (Status) and threads only; never on
# gRPC, SQLite or protobuf.
add_library(gaga_core
  math.cc
  trunk.cc
  pose_tree.cc
  quad.cc
  model.cc
  kinematics.cc
  explore.cc
  organize.cc
  ga.cc
  exact.cc
  exact_quad.cc
  animate.cc
  pipeline.cc
  export.cc
  gltf.cc
  opensim.cc
  svg.cc
  stage_keys.cc
  quad_trackway.cc
  space_view.cc
  model_ops.cc
  rom_perturb.cc
  refine.cc
  study_stats.cc
  estimate.cc
)
target_include_directories(gaga_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_core
  PUBLIC absl::status absl::statusor absl::strings absl::str_format absl::flat_hash_map Threads::Threads
  PRIVATE gaga_warnings)
target_compile_options(gaga_core PRIVATE -O3)
