# The C library: public header in include/, implementation in src/, the
# sphnb-search tool in cli/.

find_package(Threads REQUIRED)

set(SPHNB_HAS_GLSL 0)
set(sphnb_sources
  src/context.c
  src/config.c
  src/labels.c
  src/table.c
  src/take.c
  src/validate.c
  src/parallel.c
  src/radix_sort.c
  src/cpu_backend.c
  src/cpu_grid.c
  src/cpu_sort.c
  src/cpu_groups.c
  src/cpu_count.c
  src/cpu_emit.c
  src/cpu_kernels.c
  src/cpu_nested.c
  src/output.c
  src/sort_small.c
  src/writer.c
  src/skin.c
  src/smoothing.c)

if(SPHNB_WITH_GLSL)
  include(${CMAKE_CURRENT_SOURCE_DIR}/src/glsl/glsl.cmake)
endif()

configure_file(include/sphnb/sphnb_version.h.in
  ${CMAKE_CURRENT_BINARY_DIR}/include/sphnb/sphnb_version.h @ONLY)

add_library(sphnb ${sphnb_sources})
add_library(sphnb::sphnb ALIAS sphnb)

include(GenerateExportHeader)
generate_export_header(sphnb
  BASE_NAME sphnb
  EXPORT_MACRO_NAME SPHNB_API
  EXPORT_FILE_NAME ${CMAKE_CURRENT_BINARY_DIR}/include/sphnb/sphnb_export.h)

target_include_directories(sphnb
  PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE src ${CMAKE_CURRENT_BINARY_DIR}/src)
set_target_properties(sphnb PROPERTIES
  C_VISIBILITY_PRESET hidden
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}
  EXPORT_NAME sphnb)
# Distance decisions must be the plain double expression of the neighbour
# definition: no fused multiply-add, whatever the target.
target_compile_options(sphnb PRIVATE
  $<$<C_COMPILER_ID:GNU,Clang>:-ffp-contract=off -fno-math-errno>)
# POSIX (clock_gettime, sysconf, pthreads) on top of strict C11.
target_compile_definitions(sphnb PRIVATE _POSIX_C_SOURCE=200809L)
if(SPHNB_INEXACT_SWITCHES)
  target_compile_definitions(sphnb PRIVATE SPHNB_INEXACT_SWITCHES=1)
endif()
target_link_libraries(sphnb PRIVATE Threads::Threads m)
if(SPHNB_WITH_GLSL)
  sphnb_add_glsl(sphnb)
endif()

if(SPHNB_BUILD_CLI)
  add_executable(sphnb-search cli/sphnb_search.c cli/read_points.c)
  target_compile_definitions(sphnb-search PRIVATE _POSIX_C_SOURCE=200809L)
  target_link_libraries(sphnb-search PRIVATE sphnb m)
  install(TARGETS sphnb-search RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

# Installation: library, headers, CMake package, pkg-config file.
install(TARGETS sphnb EXPORT sphnbTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES include/sphnb/sphnb.h
  ${CMAKE_CURRENT_BINARY_DIR}/include/sphnb/sphnb_export.h
  ${CMAKE_CURRENT_BINARY_DIR}/include/sphnb/sphnb_version.h
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/sphnb)
install(EXPORT sphnbTargets NAMESPACE sphnb::
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sphnb)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/sphnbConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/sphnbConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sphnb)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/sphnbConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/sphnbConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/sphnbConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sphnb)
file(RELATIVE_PATH SPHNB_PC_TO_PREFIX
  /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)
configure_file(${PROJECT_SOURCE_DIR}/cmake/sphnb.pc.in ${CMAKE_CURRENT_BINARY_DIR}/sphnb.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/sphnb.pc
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
