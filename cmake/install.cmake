# `cmake --install build --prefix DIR` installs the libraries, their headers, the bundled URDFs and a CMake
# package, so that another project builds on kappa with
#   find_package(kappa REQUIRED)              # CMAKE_PREFIX_PATH=DIR
#   target_link_libraries(app PRIVATE kappa::systems kappa::simbody)
# (tests/install/ is such a project, built by ctest against a fresh install).
include(CMakePackageConfigHelpers)

set(KAPPA_INSTALL_CMAKE_DIR "${CMAKE_INSTALL_LIBDIR}/cmake/kappa")
set(KAPPA_INSTALL_URDF_DIR "${CMAKE_INSTALL_DATADIR}/kappa/urdf")

set(kappa_targets)
foreach(library IN LISTS KAPPA_LIBRARIES)
  list(APPEND kappa_targets kappa_${library})
endforeach()
install(TARGETS ${kappa_targets} EXPORT kappaTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# Every public header, under include/kappa/ with the tree's layout. urdf_loader_internal.h includes Simbody
# (whose headers need NDEBUG undefined): it stays inside kappa_simbody.
install(DIRECTORY framework models systems diagrams
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/kappa
        FILES_MATCHING PATTERN "*.h"
        PATTERN "urdf_loader_internal.h" EXCLUDE
        PATTERN "urdf" EXCLUDE)
install(DIRECTORY models/urdf/ DESTINATION ${KAPPA_INSTALL_URDF_DIR} FILES_MATCHING PATTERN "*.urdf")
# The pages the headers' comments cite (docs/paper.md, docs/simbody.md), next to the headers' users.
# (CMAKE_INSTALL_DOCDIR would be a parent project's folder under add_subdirectory.)
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DATAROOTDIR}/doc/kappa FILES_MATCHING PATTERN "*.md")

install(EXPORT kappaTargets NAMESPACE kappa:: DESTINATION ${KAPPA_INSTALL_CMAKE_DIR})
configure_package_config_file(cmake/kappaConfig.cmake.in "${PROJECT_BINARY_DIR}/kappaConfig.cmake"
                              INSTALL_DESTINATION ${KAPPA_INSTALL_CMAKE_DIR}
                              PATH_VARS KAPPA_INSTALL_URDF_DIR)
write_basic_package_version_file("${PROJECT_BINARY_DIR}/kappaConfigVersion.cmake" COMPATIBILITY SameMinorVersion)
install(FILES "${PROJECT_BINARY_DIR}/kappaConfig.cmake" "${PROJECT_BINARY_DIR}/kappaConfigVersion.cmake"
        DESTINATION ${KAPPA_INSTALL_CMAKE_DIR})
