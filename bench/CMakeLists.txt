# Benchmarks print ratios against baselines measured in the same process (absolute times on a shared
# machine vary; ratios hold). Run: ./build/bench/framework_bench and ./build/bench/simbody_bench.
# Each ratio is of medians over runs of the two sides alternated in one loop, which is what keeps it steady
# on a loaded host; that is a few lines in each benchmark, so they do not use Google Benchmark.
add_executable(framework_bench framework_bench.cc)
target_link_libraries(framework_bench PRIVATE kappa_diagrams CLI11::CLI11)

add_executable(simbody_bench simbody_bench.cc)
# Includes Simbody through models/urdf_loader_internal.h: NDEBUG must stay undefined (Simbody 3.7 layout).
target_compile_options(simbody_bench PRIVATE -UNDEBUG)
target_link_libraries(simbody_bench PRIVATE kappa_simbody SimTKsimbody SimTKmath SimTKcommon)
target_compile_definitions(simbody_bench PRIVATE KAPPA_URDF_DIR="${PROJECT_SOURCE_DIR}/models/urdf")
