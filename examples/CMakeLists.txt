add_executable(paper_comparison paper_comparison/main.cc)
target_link_libraries(paper_comparison PRIVATE kappa_diagrams CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(paper_comparison PRIVATE
  KAPPA_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/paper_comparison/plot_figures.py")
