add_executable(paper_comparison paper_comparison/main.cc)
target_link_libraries(paper_comparison PRIVATE kappa_diagrams CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(paper_comparison PRIVATE
  KAPPA_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/paper_comparison/plot_figures.py")

add_executable(custom_loop custom_loop/main.cc)
target_link_libraries(custom_loop PRIVATE kappa_systems kappa_simbody)
if(KAPPA_BUILD_TESTS)
  add_test(NAME examples.custom_loop COMMAND custom_loop ${CMAKE_CURRENT_BINARY_DIR}/custom_loop_q.csv
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endif()
