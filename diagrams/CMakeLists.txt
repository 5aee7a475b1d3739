# kappa_diagrams: ready-made diagrams (the paper's closed loop).
add_library(kappa_diagrams paper_loop.cc scenario.cc)
target_link_libraries(kappa_diagrams PUBLIC kappa_systems kappa_simbody PRIVATE nlohmann_json::nlohmann_json)
