# C tests of the library and the CLI. Every search result is compared with the
# double-precision brute force in test_reference.c; a mismatch fails the test.
#
#   test_search     correctness cases, every flag combination (CMocka)
#   test_threads    N >= 70000, threads 1 / 2 / 3 give identical, exact results
#   test_config_abi callers built against a smaller sphnb_config; bad sizes
#   test_api        misuse, error codes and messages, output limit, injected
#                   allocation failure (counting allocator), progress abort
#   test_real_data  real SPH frames from SPHNB_SHARED_DATA (skipped if absent)
#   test_sets       point sets, activation tables and masks (sphnb_search_sets)
#   test_labels     particles labelled by set (sphnb_search_labelled), caller order
#   test_table      the activation-table grammar (sphnb_parse_table) of both front ends
#   test_take       result arrays handed to the caller (sphnb_take_output), also
#                   under valgrind: they outlive the context, freed once
#   test_sink       pairs handed to a pair sink equal the pair array
#   test_skin       candidates kept between steps (sphnb_config::skin) stay exact
#   test_periodic   periodic boxes against the brute force over every image
#   test_smoothing  per-particle smoothing lengths (gather, scatter, symmetric,
#                   mean), strict inequality and pair flags against a brute force
#   cli_*           sphnb-search driven by test_cli.py (Python stdlib only)

find_package(Threads REQUIRED)

add_library(sphnb_test_common STATIC test_common.c test_reference.c)
target_link_libraries(sphnb_test_common PUBLIC sphnb cmocka_lib Threads::Threads m)
target_compile_definitions(sphnb_test_common PUBLIC _POSIX_C_SOURCE=200809L)
# The reference must make the plain double decision: no fused multiply-add.
target_compile_options(sphnb_test_common PRIVATE
  $<$<C_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)

set(_sphnb_c_tests test_search test_threads test_api test_config_abi test_real_data test_sets test_labels test_table test_take
  test_sink test_skin test_periodic test_smoothing)
foreach(t IN LISTS _sphnb_c_tests)
  add_executable(${t} ${t}.c)
  target_link_libraries(${t} PRIVATE sphnb_test_common)
  target_compile_options(${t} PRIVATE $<$<C_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)
  add_test(NAME c_${t} COMMAND ${t})
  # room for the ASan / UBSan build (scripts/sanitize.sh), 3-4x slower:
  # test_smoothing's scalar-kernel variant took 120 s there
  set_tests_properties(c_${t} PROPERTIES
    TIMEOUT 300
    LABELS "c")
endforeach()

# Ownership transfer under valgrind: a taken block is freed exactly once, by
# the caller, after the context is gone; nothing else leaks. Not in
# sanitizer builds (scripts/sanitize.sh): ASan and valgrind exclude each
# other, and ASan's leak check covers test_take there.
find_program(SPHNB_VALGRIND valgrind)
if(SPHNB_VALGRIND AND NOT CMAKE_C_FLAGS MATCHES "sanitize")
  add_test(NAME c_test_take_valgrind COMMAND ${SPHNB_VALGRIND} --error-exitcode=9
    --leak-check=full --errors-for-leak-kinds=definite,indirect $<TARGET_FILE:test_take>)
  set_tests_properties(c_test_take_valgrind PROPERTIES TIMEOUT 300 LABELS "c")
endif()

# The CPU backend picks its kernels (AVX2 or scalar) and its precision (float
# with an exact double re-decision band, or double) at run time; these
# environment switches of the backend force the other paths, so each one is
# checked against the brute force whatever this machine would pick.
foreach(t IN ITEMS test_search test_real_data test_sets test_labels test_sink test_skin test_periodic
    test_smoothing)
  add_test(NAME c_${t}_scalar_kernels COMMAND ${t})
  add_test(NAME c_${t}_double_precision COMMAND ${t})
  set_tests_properties(c_${t}_scalar_kernels PROPERTIES TIMEOUT 300 LABELS "c"
    ENVIRONMENT "SPHNB_CPU_KERNEL=scalar")
  set_tests_properties(c_${t}_double_precision PROPERTIES TIMEOUT 300 LABELS "c"
    ENVIRONMENT "SPHNB_CPU_PRECISION=double")
endforeach()

# SPHNB_CPU_HIT_MASKS=off: the emit tests every distance again (the find
# kernels), as it does past the hit-mask budget on dense clusters.
foreach(t IN ITEMS test_search test_sink test_periodic test_smoothing)
  add_test(NAME c_${t}_no_hit_masks COMMAND ${t})
  set_tests_properties(c_${t}_no_hit_masks PROPERTIES TIMEOUT 300 LABELS "c"
    ENVIRONMENT "SPHNB_CPU_HIT_MASKS=off")
endforeach()

# test_smoothing is the longest (120k particles through two thread counts,
# every definition, brute forces): its scalar-kernel variant took 187 s in
# the ASan build of an idle CI machine and ran past 300 s on a loaded one
set_tests_properties(c_test_smoothing c_test_smoothing_scalar_kernels
  c_test_smoothing_double_precision c_test_smoothing_no_hit_masks PROPERTIES TIMEOUT 600)

# SPHNB_CPU_BAND=off would make the float test inexact: a library built
# without SPHNB_INEXACT_SWITCHES ignores it, and stays exact.
if(NOT SPHNB_INEXACT_SWITCHES)
  add_test(NAME c_test_search_band_switch_ignored COMMAND test_search)
  set_tests_properties(c_test_search_band_switch_ignored PROPERTIES TIMEOUT 120 LABELS "c"
    ENVIRONMENT "SPHNB_CPU_BAND=off")
endif()

# The real frames: VTU appended data is zlib-compressed; without zlib that
# frame is skipped with a message.
find_package(ZLIB QUIET)
if(ZLIB_FOUND)
  target_link_libraries(test_real_data PRIVATE ZLIB::ZLIB)
  target_compile_definitions(test_real_data PRIVATE SPHNB_TEST_HAVE_ZLIB=1)
endif()
# The configured folder reaches the test as SPHNB_SHARED_DATA_CONFIGURED;
# SPHNB_SHARED_DATA in the environment at run time takes precedence. Exit
# code 77 (every frame skipped: no data) shows as "Skipped" in ctest.
set_tests_properties(c_test_real_data PROPERTIES
  ENVIRONMENT "SPHNB_SHARED_DATA_CONFIGURED=${SPHNB_SHARED_DATA}"
  SKIP_RETURN_CODE 77)
set_tests_properties(c_test_real_data_scalar_kernels PROPERTIES
  ENVIRONMENT "SPHNB_CPU_KERNEL=scalar;SPHNB_SHARED_DATA_CONFIGURED=${SPHNB_SHARED_DATA}"
  SKIP_RETURN_CODE 77)
set_tests_properties(c_test_real_data_double_precision PROPERTIES
  ENVIRONMENT "SPHNB_CPU_PRECISION=double;SPHNB_SHARED_DATA_CONFIGURED=${SPHNB_SHARED_DATA}"
  SKIP_RETURN_CODE 77)

# ---- CLI tests (Python 3 standard library only) ----
if(TARGET sphnb-search)
  find_program(SPHNB_TEST_PYTHON NAMES python3
    HINTS /usr/bin NO_DEFAULT_PATH)
  if(NOT SPHNB_TEST_PYTHON)
    find_program(SPHNB_TEST_PYTHON NAMES python3)
  endif()
  if(SPHNB_TEST_PYTHON)
    set(_cli_cases text_input raw_input outputs json errors usage_errors order periodic)
    foreach(c IN LISTS _cli_cases)
      add_test(NAME cli_${c}
        COMMAND ${SPHNB_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_cli.py
          --cli $<TARGET_FILE:sphnb-search>
          --work ${CMAKE_CURRENT_BINARY_DIR}/cli_work/${c}
          ${c})
      set_tests_properties(cli_${c} PROPERTIES TIMEOUT 120 LABELS "cli")
    endforeach()
  else()
    message(STATUS "sphnb tests: no python3, CLI tests not added")
  endif()
endif()

# sphnb-search --sets / --active / --mask against a numpy brute force.
find_program(SPHNB_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(SPHNB_BUILD_CLI AND SPHNB_SYSTEM_PYTHON)
  add_test(NAME cli_sets
    COMMAND ${SPHNB_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_sets.py
      --cli $<TARGET_FILE:sphnb-search> --work ${CMAKE_CURRENT_BINARY_DIR}/cli_work/sets)
  set_tests_properties(cli_sets PROPERTIES TIMEOUT 120 LABELS "cli")
  # --smoothing-length / --support / --definition / --strict, the same way.
  add_test(NAME cli_smoothing
    COMMAND ${SPHNB_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_smoothing.py
      --cli $<TARGET_FILE:sphnb-search> --work ${CMAKE_CURRENT_BINARY_DIR}/cli_work/smoothing)
  set_tests_properties(cli_smoothing PROPERTIES TIMEOUT 120 LABELS "cli")
endif()
