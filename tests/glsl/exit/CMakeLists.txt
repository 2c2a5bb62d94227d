# Process-exit paths of a GLSL context (issue 12): the context is destroyed
# during exit in every order libraries can be finalised in, or never, from
# another thread, or used in a forked child. exit_module (with libsphnb and
# libEGL) is dlopen()ed first, then exit_late, which depends on neither: its
# destructor runs after libEGL's, as ParaView's session teardown does.

add_library(sphnb_exit_late MODULE exit_late.c)
add_library(sphnb_exit_module MODULE exit_module.c)
target_link_libraries(sphnb_exit_module PRIVATE sphnb)
add_executable(test_exit_paths test_exit_paths.c)
target_link_libraries(test_exit_paths PRIVATE Threads::Threads ${CMAKE_DL_LIBS})
add_dependencies(test_exit_paths sphnb_exit_late sphnb_exit_module)

set(modes alive atexit-before atexit-after late-destructor late-destroy other-thread fork)
foreach(mode IN LISTS modes)
  add_test(NAME glsl.exit.${mode} COMMAND ${SPHNB_SYSTEM_PYTHON}
    ${CMAKE_CURRENT_SOURCE_DIR}/exit_paths.py --program $<TARGET_FILE:test_exit_paths>
    --module $<TARGET_FILE:sphnb_exit_module> --late $<TARGET_FILE:sphnb_exit_late> --mode ${mode} --runs 3)
  set_tests_properties(glsl.exit.${mode} PROPERTIES TIMEOUT 120
    SKIP_REGULAR_EXPRESSION "exit-paths: skipped:")
endforeach()
# memcheck sees the EGL use-after-free that a plain run may survive.
# Not in sanitizer builds (scripts/sanitize.sh): ASan and valgrind exclude
# each other there, and ASan runs the plain modes.
find_program(SPHNB_VALGRIND valgrind)
if(SPHNB_VALGRIND AND NOT CMAKE_C_FLAGS MATCHES "sanitize")
  foreach(mode late-destroy alive)
    add_test(NAME glsl.exit.${mode}_valgrind COMMAND ${SPHNB_SYSTEM_PYTHON}
      ${CMAKE_CURRENT_SOURCE_DIR}/exit_paths.py --program $<TARGET_FILE:test_exit_paths>
      --module $<TARGET_FILE:sphnb_exit_module> --late $<TARGET_FILE:sphnb_exit_late> --mode ${mode} --runs 1
      --valgrind ${SPHNB_VALGRIND})
    set_tests_properties(glsl.exit.${mode}_valgrind PROPERTIES TIMEOUT 300
      SKIP_REGULAR_EXPRESSION "exit-paths: skipped:")
  endforeach()
endif()
