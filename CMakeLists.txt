cmake_minimum_required(VERSION 3.16)
project(sphnb VERSION 0.1.0 LANGUAGES C)

# Layout: lib/ (the C library and its CLI), shaders/ (GLSL passes embedded into
# lib), plugin/ (VTK filter + ParaView plugin), tests/, bench/, data/.

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

option(SPHNB_WITH_GLSL   "Build the GLSL backend (needs EGL, OpenGL, GLEW)" ON)
option(SPHNB_WITH_PLUGIN "Build the VTK filter and the ParaView plugin" ON)
option(SPHNB_BUILD_CLI   "Build the sphnb-search command-line tool" ON)
option(SPHNB_BUILD_TESTS "Build the tests (needs CMocka)" ON)
option(SPHNB_BUILD_BENCH "Build the benchmark programs in bench/" ON)
option(BUILD_SHARED_LIBS "Build shared libraries" ON)
# Environment switches that make the library inexact (SPHNB_CPU_BAND=off: a
# float test without the exactness band, for the benchmark that measures what
# exactness costs) exist only in a library built with this option: never in
# a library in use.
option(SPHNB_INEXACT_SWITCHES "Test/benchmark builds: honour SPHNB_CPU_BAND=off (inexact)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  add_compile_options(-Wall -Wextra)
endif()

add_subdirectory(lib)

if(SPHNB_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(SPHNB_WITH_PLUGIN)
  add_subdirectory(plugin)
endif()

if(SPHNB_BUILD_BENCH)
  add_subdirectory(bench)
endif()
