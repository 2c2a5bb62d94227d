# GLSL backend tests (CMocka): every case is run on the GLSL backend and on
# the CPU backend and the results must be identical, bit for bit. They run on
# whatever EGL device the machine has (llvmpipe in CI) and skip with a reason
# when no EGL display can be initialised.

find_package(OpenGL REQUIRED COMPONENTS EGL)
find_package(Threads REQUIRED)

add_executable(test_glsl test_glsl.c)
target_link_libraries(test_glsl PRIVATE sphnb cmocka_lib OpenGL::EGL Threads::Threads m)
target_compile_definitions(test_glsl PRIVATE _POSIX_C_SOURCE=200809L
  SPHNB_GLSL_TEST_DATA="${SPHNB_SHARED_DATA}")
add_test(NAME glsl.backend COMMAND test_glsl)
set_tests_properties(glsl.backend PROPERTIES TIMEOUT 300)

# The output limit refuses the same searches on both backends.
add_executable(test_glsl_output_limit test_output_limit.c)
target_link_libraries(test_glsl_output_limit PRIVATE sphnb cmocka_lib)
add_test(NAME glsl.output_limit COMMAND test_glsl_output_limit)
set_tests_properties(glsl.output_limit PROPERTIES TIMEOUT 120)

# A machine without any EGL vendor: the GLSL backend reports
# SPHNB_ERR_BACKEND_UNAVAILABLE and AUTO falls back to the CPU.
add_executable(test_glsl_no_egl test_glsl_no_egl.c)
target_link_libraries(test_glsl_no_egl PRIVATE sphnb cmocka_lib)
add_test(NAME glsl.no_egl COMMAND test_glsl_no_egl)
set_tests_properties(glsl.no_egl PROPERTIES TIMEOUT 60
  ENVIRONMENT "__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent")

# The CLI: sphnb-search --backend glsl writes what --backend cpu writes.
if(TARGET sphnb-search)
  add_test(NAME glsl.cli COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:sphnb-search>
    -DWORK=${CMAKE_CURRENT_BINARY_DIR}/cli_glsl -P ${CMAKE_CURRENT_SOURCE_DIR}/cli_glsl.cmake)
  set_tests_properties(glsl.cli PROPERTIES TIMEOUT 120 SKIP_REGULAR_EXPRESSION "skipped:")
  # ... and with --sets / --active / --mask (binary inputs: a Python script)
  find_program(SPHNB_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(SPHNB_SYSTEM_PYTHON)
    add_test(NAME glsl.cli_sets COMMAND ${SPHNB_SYSTEM_PYTHON}
      ${CMAKE_CURRENT_SOURCE_DIR}/cli_glsl_sets.py --cli $<TARGET_FILE:sphnb-search>
      --work ${CMAKE_CURRENT_BINARY_DIR}/cli_glsl_sets)
    set_tests_properties(glsl.cli_sets PROPERTIES TIMEOUT 120
      SKIP_REGULAR_EXPRESSION "skipped:")
  endif()
endif()

add_subdirectory(exit)

# Per-pass timings on llvmpipe (bench/GLSL_TIMINGS.md); built, not run by ctest.
add_executable(sphnb_glsl_timings ${PROJECT_SOURCE_DIR}/bench/glsl_timings.c)
target_link_libraries(sphnb_glsl_timings PRIVATE sphnb m)
target_compile_definitions(sphnb_glsl_timings PRIVATE _POSIX_C_SOURCE=200809L)

# Filtered against unfiltered GLSL searches (bench/GLSL_SETS.md); built, not run by ctest.
add_executable(sphnb_glsl_sets ${PROJECT_SOURCE_DIR}/bench/glsl_sets.c)
target_link_libraries(sphnb_glsl_sets PRIVATE sphnb)
