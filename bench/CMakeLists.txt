# Benchmark programs (not tests; run by the scripts in this folder).
add_executable(plain_grid plain_grid.c)
target_compile_definitions(plain_grid PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(plain_grid PRIVATE m)
