# Benchmark programs (not tests; run by the scripts in this folder).
#
#   plain_grid          single-threaded float grid baseline (bench_cpu.py)
#   sphnb_bench         one timed search through the C API, every setting
#   compare_result      error of a result against the exact reference
#   vtk_locator_bench   VTK's vtkStaticPointLocator peer (only with ParaView)
#   bench_steps         point sets in a tank, a fresh and a kept context per step (bench_sets.sh)
#   bench_skin          candidates kept between steps (skin) against a search every step
#   treensearch_bench,  the peers TreeNSearch and CompactNSearch (bench_peers.py), only
#   compactnsearch_bench  with -DSPHNB_PEERS_DIR (see below)
#   bench_periodic      a fully periodic box against the open one, side by side
#   bench_modes         one search a mode, for callgrind instruction counts
#
# run_benchmarks.py drives them; `run_benchmarks.py --quick` is a ctest smoke
# test (tiny sizes, no timing asserted, BENCHMARKS.md left alone).
add_executable(plain_grid plain_grid.c)
target_compile_definitions(plain_grid PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(plain_grid PRIVATE m)

add_executable(sphnb_bench sphnb_bench.c)
target_compile_definitions(sphnb_bench PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(sphnb_bench PRIVATE sphnb)

add_executable(compare_result compare_result.c)

# The VTK peer, against the VTK 9.2 that ParaView 5.11 bundles (found the
# way plugin/ finds it: named components only).
find_package(ParaView 5.11 QUIET
  COMPONENTS RemotingCore RemotingServerManager VTKExtensionsCore)
if(ParaView_FOUND)
  enable_language(CXX)
  add_executable(vtk_locator_bench vtk_locator_bench.cxx)
  set_target_properties(vtk_locator_bench PROPERTIES
    CXX_STANDARD 11 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
  target_compile_options(vtk_locator_bench PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
  target_link_libraries(vtk_locator_bench PRIVATE VTK::CommonCore VTK::CommonDataModel)
else()
  message(STATUS "bench: ParaView/VTK not found, the vtkStaticPointLocator peer is not built")
endif()

if(SPHNB_BUILD_TESTS)
  find_program(SPHNB_BENCH_PYTHON NAMES python3.11 python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(SPHNB_BENCH_PYTHON)
    add_test(NAME bench_smoke
      COMMAND ${SPHNB_BENCH_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/run_benchmarks.py --quick
              --build ${CMAKE_BINARY_DIR} --out ${CMAKE_CURRENT_BINARY_DIR}/smoke)
    set_tests_properties(bench_smoke PROPERTIES TIMEOUT 120 LABELS bench)
  endif()
endif()

# Skipping (point sets) and reuse between steps, through the C API.
add_executable(bench_steps bench_steps.c)
target_compile_definitions(bench_steps PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(bench_steps PRIVATE sphnb m)

add_executable(bench_skin bench_skin.c)
target_compile_definitions(bench_skin PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(bench_skin PRIVATE sphnb m)

# Peers measured side by side by bench_peers.py, compiled from their own
# sources in a folder the user gives (nothing of theirs is in this
# repository):
#   git clone https://github.com/InteractiveComputerGraphics/TreeNSearch DIR/TreeNSearch
#   git clone https://github.com/InteractiveComputerGraphics/CompactNSearch DIR/CompactNSearch
#   cmake -S . -B build -DSPHNB_PEERS_DIR=DIR
# TreeNSearch's CMakeLists asks for CMake 3.28, so its one source file is
# compiled here with the flags it needs (C++17, AVX, OpenMP); CompactNSearch
# as its CMakeLists builds it by default (USE_DOUBLE, OpenMP).
set(SPHNB_PEERS_DIR "" CACHE PATH
  "Folder holding TreeNSearch/ and CompactNSearch/ source trees (peer benchmarks)")
if(SPHNB_PEERS_DIR)
  enable_language(CXX)
  find_package(OpenMP REQUIRED COMPONENTS CXX)
  set(tns ${SPHNB_PEERS_DIR}/TreeNSearch/TreeNSearch)
  if(EXISTS ${tns}/source/TreeNSearch.cpp)
    add_executable(treensearch_bench peers/treensearch_bench.cpp ${tns}/source/TreeNSearch.cpp)
    target_include_directories(treensearch_bench PRIVATE ${tns}/source ${tns}/extern)
    target_compile_options(treensearch_bench PRIVATE -O3 -march=native -mavx -w)
    set_target_properties(treensearch_bench PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
    target_link_libraries(treensearch_bench PRIVATE OpenMP::OpenMP_CXX Threads::Threads)
  else()
    message(WARNING "SPHNB_PEERS_DIR: ${tns}/source/TreeNSearch.cpp not found, no TreeNSearch peer")
  endif()
  set(cns ${SPHNB_PEERS_DIR}/CompactNSearch)
  if(EXISTS ${cns}/src/CompactNSearch.cpp)
    add_executable(compactnsearch_bench peers/compactnsearch_bench.cpp ${cns}/src/CompactNSearch.cpp)
    target_include_directories(compactnsearch_bench PRIVATE ${cns}/include ${cns}/extern)
    target_compile_definitions(compactnsearch_bench PRIVATE USE_DOUBLE)
    target_compile_options(compactnsearch_bench PRIVATE -O3 -w)
    set_target_properties(compactnsearch_bench PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
    target_link_libraries(compactnsearch_bench PRIVATE OpenMP::OpenMP_CXX)
  else()
    message(WARNING "SPHNB_PEERS_DIR: ${cns}/src/CompactNSearch.cpp not found, no CompactNSearch peer")
  endif()
endif()
# One search a mode on a generated block, for callgrind instruction counts
# before / after a change (BENCHMARKS.md, "Instruction counts by mode").
# Periodic box against the open one, side by side (issue 15).
add_executable(bench_periodic bench_periodic.c)
target_compile_definitions(bench_periodic PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(bench_periodic PRIVATE sphnb m)
add_executable(bench_modes bench_modes.c)
target_link_libraries(bench_modes PRIVATE sphnb m)
