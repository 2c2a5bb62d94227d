# Tests, one folder per part of the project:
#   c/        the C library and the CLI against brute force (CMocka)
#   install/  a separate project built against the installed library
#   glsl/     the GLSL backend against the CPU backend (CMocka, llvmpipe)
#   plugin/   the VTK filter (C++) and the ParaView plugin (pvbatch)

find_path(CMOCKA_INCLUDE_DIR cmocka.h REQUIRED)
find_library(CMOCKA_LIBRARY cmocka REQUIRED)
add_library(cmocka_lib INTERFACE)
target_include_directories(cmocka_lib INTERFACE ${CMOCKA_INCLUDE_DIR})
target_link_libraries(cmocka_lib INTERFACE ${CMOCKA_LIBRARY})

# Real SPH frames used when present (never copied into the repository).
set(SPHNB_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
  "Folder with real SPH output frames (tests skip when absent)")

add_subdirectory(c)
add_subdirectory(install)
if(SPHNB_WITH_GLSL AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/glsl/CMakeLists.txt)
  add_subdirectory(glsl)
endif()
if(SPHNB_WITH_PLUGIN AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/plugin/CMakeLists.txt)
  add_subdirectory(plugin)
endif()
add_subdirectory(stress)
