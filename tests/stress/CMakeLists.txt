# Stress tests (issue 6): numerical stability and bad input on every front
# end. Reuses the brute force and helpers of tests/c (sphnb_test_common).
#
#   stress_metamorphic      translation / permutation / power-of-two scaling /
#                           thread and repeat determinism, CPU and GLSL
#   stress_adversarial      one-cell clusters, ties at r on axes and diagonals,
#                           cell boundaries, denormals, clusters 1e12 apart,
#                           r = 1e-30 / 1e30, lines, CPU and GLSL
#   stress_bad_input        bad input through the C API on both backends
#   stress_large            10M particles, counts only (LABELS large)
#   stress_fuzz             fuzz_search.c: corpus replay + bounded random
#                           mutation, every input against the brute force
#   stress_cli_*            sphnb-search: malformed / truncated files
#   stress_filter_*, stress_pv_*   VTK filter and ParaView (pvbatch) bad input
#   stress_libfuzzer        libFuzzer, clang builds only (scripts/fuzz.sh)
#   stress_tiny_radius, stress_cell_size_inf, stress_cli_mask_leak
#                           reproducers of bugs these tests found, kept as
#                           regular tests since the fixes
# GLSL cases skip with the reason when no EGL display exists. Outside ctest:
# scripts/sanitize.sh (ASan+UBSan), scripts/valgrind.sh, scripts/fuzz.sh; a
# test binary takes a CMocka name filter, e.g. test_adversarial "*_cpu".

add_library(sphnb_stress_common STATIC stress_common.c)
target_link_libraries(sphnb_stress_common PUBLIC sphnb_test_common)
target_include_directories(sphnb_stress_common PUBLIC ${PROJECT_SOURCE_DIR}/tests/c)
target_compile_options(sphnb_stress_common PRIVATE
  $<$<C_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)

function(sphnb_stress_test name)
  add_executable(${name} ${name}.c)
  target_link_libraries(${name} PRIVATE sphnb_stress_common)
  target_compile_options(${name} PRIVATE $<$<C_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)
endfunction()

sphnb_stress_test(test_metamorphic)
add_test(NAME stress_metamorphic COMMAND test_metamorphic)
set_tests_properties(stress_metamorphic PROPERTIES TIMEOUT 600 LABELS "stress")
# The CPU backend's other run-time paths: scalar kernels, double throughout.
add_test(NAME stress_metamorphic_scalar_kernels COMMAND test_metamorphic "*_cpu")
add_test(NAME stress_metamorphic_double_precision COMMAND test_metamorphic "*_cpu")
set_tests_properties(stress_metamorphic_scalar_kernels PROPERTIES TIMEOUT 600 LABELS "stress"
  ENVIRONMENT "SPHNB_CPU_KERNEL=scalar")
set_tests_properties(stress_metamorphic_double_precision PROPERTIES TIMEOUT 600 LABELS "stress"
  ENVIRONMENT "SPHNB_CPU_PRECISION=double")

sphnb_stress_test(test_adversarial)
add_test(NAME stress_adversarial COMMAND test_adversarial)
add_test(NAME stress_adversarial_scalar_kernels COMMAND test_adversarial "*_cpu")
add_test(NAME stress_adversarial_double_precision COMMAND test_adversarial "*_cpu")
set_tests_properties(stress_adversarial PROPERTIES TIMEOUT 600 LABELS "stress")
set_tests_properties(stress_adversarial_scalar_kernels PROPERTIES TIMEOUT 600 LABELS "stress"
  ENVIRONMENT "SPHNB_CPU_KERNEL=scalar")
set_tests_properties(stress_adversarial_double_precision PROPERTIES TIMEOUT 600 LABELS "stress"
  ENVIRONMENT "SPHNB_CPU_PRECISION=double")

# ---- reproducers of the library bugs these tests found (all fixed) ----
# Fixed (c0fa13b and the int64 bound after it): now regular tests.
sphnb_stress_test(bug_cell_size_inf)
add_test(NAME stress_cell_size_inf COMMAND bug_cell_size_inf)
set_tests_properties(stress_cell_size_inf PROPERTIES TIMEOUT 60 LABELS "stress")
# Fixed upstream (c16378b CPU, 55c1acf GLSL): now a regular test.
sphnb_stress_test(bug_tiny_radius)
add_test(NAME stress_tiny_radius COMMAND bug_tiny_radius)
set_tests_properties(stress_tiny_radius PROPERTIES
  TIMEOUT 60 LABELS "stress" SKIP_RETURN_CODE 77)

sphnb_stress_test(test_bad_input)
add_test(NAME stress_bad_input COMMAND test_bad_input)
set_tests_properties(stress_bad_input PROPERTIES TIMEOUT 300 LABELS "stress")

sphnb_stress_test(test_large)
add_test(NAME stress_large COMMAND test_large)
set_tests_properties(stress_large PROPERTIES TIMEOUT 900 LABELS "stress;large"
  SKIP_RETURN_CODE 77)

# ---- fuzzing: fuzz_search.c (every input against the brute force) ----
# The standalone driver runs everywhere: corpus replay + 20 s of mutation.
add_executable(fuzz_search_driver fuzz_driver.c fuzz_search.c)
target_link_libraries(fuzz_search_driver PRIVATE sphnb_stress_common)
target_compile_options(fuzz_search_driver PRIVATE $<$<C_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)
set(SPHNB_FUZZ_SECONDS 20 CACHE STRING "Seconds of random mutation in ctest stress_fuzz")
# the run's own seconds plus room for the corpus, the last input and a loaded
# machine (a fixed 300 s timed out `scripts/fuzz.sh 300`)
math(EXPR _sphnb_fuzz_timeout "${SPHNB_FUZZ_SECONDS} + 280")
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/fuzz_findings)
add_test(NAME stress_fuzz
  COMMAND fuzz_search_driver --seconds ${SPHNB_FUZZ_SECONDS}
    --save ${CMAKE_CURRENT_BINARY_DIR}/fuzz_findings ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
set_tests_properties(stress_fuzz PROPERTIES TIMEOUT ${_sphnb_fuzz_timeout} LABELS "stress;fuzz")
# libFuzzer when the compiler is clang (scripts/fuzz.sh configures such a build).
if(CMAKE_C_COMPILER_ID STREQUAL "Clang" AND SPHNB_LIBFUZZER)
  add_executable(fuzz_search_libfuzzer fuzz_search.c)
  target_link_libraries(fuzz_search_libfuzzer PRIVATE sphnb_stress_common)
  target_compile_options(fuzz_search_libfuzzer PRIVATE -fsanitize=fuzzer -ffp-contract=off)
  target_link_options(fuzz_search_libfuzzer PRIVATE -fsanitize=fuzzer)
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/libfuzzer_corpus)
  add_test(NAME stress_libfuzzer
    COMMAND fuzz_search_libfuzzer -max_total_time=${SPHNB_FUZZ_SECONDS} -rss_limit_mb=4096
      -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/fuzz_findings/
      ${CMAKE_CURRENT_BINARY_DIR}/libfuzzer_corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
  set_tests_properties(stress_libfuzzer PROPERTIES TIMEOUT ${_sphnb_fuzz_timeout} LABELS "stress;fuzz")
endif()

# ---- sphnb-search: empty, truncated, malformed files; radii; mutations ----
if(TARGET sphnb-search AND SPHNB_TEST_PYTHON)
  foreach(c empty malformed radius mutations)
    add_test(NAME stress_cli_${c}
      COMMAND ${SPHNB_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/stress_cli.py
        --cli $<TARGET_FILE:sphnb-search> --work ${CMAKE_CURRENT_BINARY_DIR}/cli_work/${c} ${c})
    set_tests_properties(stress_cli_${c} PROPERTIES TIMEOUT 300 LABELS "stress;cli")
  endforeach()
endif()

# ---- VTK filter and ParaView: bad input (the plugin build, as tests/plugin) ----
if(SPHNB_WITH_PLUGIN)
  find_package(ParaView 5.11 QUIET
    COMPONENTS RemotingCore RemotingServerManager VTKExtensionsCore)
endif()
if(SPHNB_WITH_PLUGIN AND ParaView_FOUND)
  enable_language(CXX)
  add_executable(TestStressFilter TestStressFilter.cxx)
  set_target_properties(TestStressFilter PROPERTIES
    CXX_STANDARD 11 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
  target_compile_options(TestStressFilter PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
  target_link_libraries(TestStressFilter PRIVATE
    SPHNB::SPHNeighborsFilters VTK::CommonCore VTK::CommonDataModel VTK::CommonExecutionModel)
  add_test(NAME stress_filter_bad_input COMMAND TestStressFilter)
  set_tests_properties(stress_filter_bad_input PROPERTIES TIMEOUT 120 LABELS "stress;plugin")
  find_program(SPHNB_PVBATCH pvbatch)
  if(SPHNB_PVBATCH)
    add_test(NAME stress_pv_bad_input
      COMMAND ${SPHNB_PVBATCH} ${CMAKE_CURRENT_SOURCE_DIR}/pv_bad_input.py
        --plugin $<TARGET_FILE:SPHNeighbors> --helpers ${PROJECT_SOURCE_DIR}/tests/plugin
        --work ${CMAKE_CURRENT_BINARY_DIR}/pv_work)
    set_tests_properties(stress_pv_bad_input PROPERTIES
      TIMEOUT 180 LABELS "stress;plugin" SKIP_RETURN_CODE 77
      ENVIRONMENT "DISPLAY=;PYTHONDONTWRITEBYTECODE=1")
  endif()
endif()
if(TARGET sphnb-search)
  # fixed in c0fa13b: now a regular test (valgrind)
  add_test(NAME stress_cli_mask_leak
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/bug_cli_mask_leak.sh $<TARGET_FILE:sphnb-search>
      ${CMAKE_CURRENT_BINARY_DIR}/bug_cli_mask_leak)
  set_tests_properties(stress_cli_mask_leak PROPERTIES
    TIMEOUT 120 LABELS "stress")
endif()
