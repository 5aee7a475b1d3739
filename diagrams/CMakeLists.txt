# kappa_diagrams: ready-made diagrams (the paper's closed loop) and the scenario files that configure them.
add_library(kappa_diagrams paper_loop.cc scenario.cc)
target_link_libraries(kappa_diagrams PUBLIC kappa_systems kappa_simbody PRIVATE nlohmann_json::nlohmann_json utf8cpp)
# Relative URDF paths in scenarios resolve against the source tree.
target_compile_definitions(kappa_diagrams PRIVATE KAPPA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
