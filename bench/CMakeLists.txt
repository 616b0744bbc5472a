# Benchmarks: each prints throughput and ratios against a baseline measured in
# the same run. Not part of ctest.
add_executable(explore_bench explore_bench.cc)
target_link_libraries(explore_bench PRIVATE gaga_run gaga_warnings)
target_compile_options(explore_bench PRIVATE -O3)
foreach(b organize_bench ga_bench)
  add_executable(${b} ${b}.cc)
  target_link_libraries(${b} PRIVATE gaga_run gaga_warnings)
  target_compile_options(${b} PRIVATE -O3)
endforeach()
add_executable(biped_job_bench biped_job_bench.cc)
target_link_libraries(biped_job_bench PRIVATE gaga_run gaga_warnings)
add_executable(cache_bench cache_bench.cc)
target_link_libraries(cache_bench PRIVATE gaga_run gaga_storage gaga_warnings)
add_executable(quad_job_bench quad_job_bench.cc)
target_link_libraries(quad_job_bench PRIVATE gaga_run gaga_warnings)
# The same 40-job batch through the local executor and through Slurm (needs a
# running Slurm: deploy/slurm/start-local.sh).
add_executable(executor_bench executor_bench.cc)
target_link_libraries(executor_bench PRIVATE gaga_slurm gaga_api spdlog::spdlog gaga_warnings)
add_dependencies(executor_bench gaga-server)
# One study data point (10 GA runs) through the job manager against 10 independent jobs.
add_executable(study_bench study_bench.cc)
target_link_libraries(study_bench PRIVATE gaga_api gaga_run spdlog::spdlog gaga_warnings)
# Find Quad Path between key events: exact per-pair fore lists against the pose grid.
add_executable(pose_grid_bench pose_grid_bench.cc)
target_link_libraries(pose_grid_bench PRIVATE gaga_run gaga_warnings)
target_compile_options(pose_grid_bench PRIVATE -O3)
# Exact Find Path: the optimum by branch and bound against one GA run and the brute force.
add_executable(exact_bench exact_bench.cc)
target_link_libraries(exact_bench PRIVATE gaga_run gaga_warnings)
target_compile_options(exact_bench PRIVATE -O3)
# The GA's gap to the exact optimum over seeds, for each model and limb pair.
add_executable(gap_table gap_table.cc)
target_link_libraries(gap_table PRIVATE gaga_run gaga_warnings)
target_compile_options(gap_table PRIVATE -O3)
# The trunk constraint alone for a quadruped: timings and a digest of what it keeps.
add_executable(trunk_bench trunk_bench.cc)
target_link_libraries(trunk_bench PRIVATE gaga_run gaga_warnings)
# Find Quad Path alone per model (first run and repeats sharing fore lists), with a result digest.
add_executable(find_quad_path_bench find_quad_path_bench.cc)
target_link_libraries(find_quad_path_bench PRIVATE gaga_run gaga_warnings)
target_compile_options(find_quad_path_bench PRIVATE -O3)
# Animate Path per model and limb: cycles per second, a cycle digest, and the IK's Jacobian through LimbChain against ChainTransform.
add_executable(animate_bench animate_bench.cc)
target_link_libraries(animate_bench PRIVATE gaga_run gaga_warnings)
target_compile_options(animate_bench PRIVATE -O3)
