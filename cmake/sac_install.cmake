# Installs the libraries with their module interface units and exports a CMake package, so that
# a consumer does find_package(sac CONFIG REQUIRED) and `import sac.nn;`.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

get_property(sac_module_targets GLOBAL PROPERTY SAC_MODULE_TARGETS)
install(TARGETS sac_options ${sac_module_targets}
  EXPORT sac-targets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  FILE_SET CXX_MODULES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/sac/modules)
install(EXPORT sac-targets
  NAMESPACE sac::
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sac
  CXX_MODULES_DIRECTORY cxx-modules)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/sacConfig.cmake.in
  ${PROJECT_BINARY_DIR}/sacConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sac)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/sacConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/sacConfig.cmake ${PROJECT_BINARY_DIR}/sacConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sac)
