add_executable(paper_comparison paper_comparison/main.cc)
target_link_libraries(paper_comparison PRIVATE kappa_diagrams CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(paper_comparison PRIVATE
  KAPPA_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/paper_comparison/plot_figures.py")

add_executable(custom_loop custom_loop/main.cc)
target_link_libraries(custom_loop PRIVATE kappa_systems kappa_simbody)
if(KAPPA_BUILD_TESTS)
  # A missing URDF is reported with the example's own prefix (it aborted with terminate before).
  add_test(NAME examples.custom_loop_reports_errors
           COMMAND custom_loop ${CMAKE_CURRENT_BINARY_DIR}/custom_loop_bad.csv /nonexistent/arm.urdf)
  set_tests_properties(examples.custom_loop_reports_errors PROPERTIES
                       PASS_REGULAR_EXPRESSION "custom_loop: error: URDF file '/nonexistent/arm.urdf'")
  add_test(NAME examples.custom_loop COMMAND custom_loop ${CMAKE_CURRENT_BINARY_DIR}/custom_loop_q.csv
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endif()
