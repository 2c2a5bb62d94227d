# Tests of the VTK filter (C++) and the ParaView plugin (pvbatch scripts).
#
#   plugin_filter            TestSPHNeighbors.cxx: filter vs brute force
#   plugin_pv_<reader>       sph_readers.py: a file through a ParaView reader,
#                            NeighborCount sums and line counts vs references
#   plugin_pv_composite      DualSPHysics fluid + boundary as one multiblock
#   plugin_pv_h5part         H5Part series (written with h5py), radius from h
#   plugin_pv_timeseries     a 3-step .vtp series, each step recomputed
#   plugin_pv_point_sets     sph_point_sets.py: DualSPHysics fluid + boundary as
#                            blocks, two inputs and a Type set-id array, with
#                            activation tables and a mask, vs a rule-applying
#                            numpy brute force
#   plugin_mpi_<group>       sph_mpi.py + sph_parallel.py: under mpirun -np 2 and
#                            -np 3 and a 2-rank pvserver, the serial answer (counts
#                            per particle, pairs once, ghosts) on the bundled data
#                            and the frames
#   plugin_pv_plugin_path    auto-load through PV_PLUGIN_PATH
#   plugin_pv_screenshot     PNG under xvfb-run: not blank, several colours
#   plugin_exit_<case>       exit_paths.py: ParaView processes that searched with
#                            GLSL end cleanly (pvbatch, pvserver, the GUI)
#   plugin_mpi_picture       scripts/parallel-picture.sh: the README's picture of
#                            a 2-rank search renders, both ranks' colours in it
#
# Frames in SPHNB_SHARED_DATA are optional: those tests exit 77 (skipped).

find_package(ParaView 5.11 QUIET
  COMPONENTS RemotingCore RemotingServerManager VTKExtensionsCore)
if(NOT ParaView_FOUND)
  message(STATUS "tests/plugin: ParaView not found, plugin tests not added")
  return()
endif()
enable_language(CXX)

# C++ test, VTK style: int TestSPHNeighbors(int, char*[]) in a test driver.
create_test_sourcelist(sphnb_plugin_test_sources SPHNeighborsTestDriver.cxx
  TestSPHNeighbors.cxx)
add_executable(SPHNeighborsTestDriver ${sphnb_plugin_test_sources})
set_target_properties(SPHNeighborsTestDriver PROPERTIES
  CXX_STANDARD 11 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
target_compile_options(SPHNeighborsTestDriver PRIVATE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
target_link_libraries(SPHNeighborsTestDriver PRIVATE
  SPHNB::SPHNeighborsFilters VTK::CommonCore VTK::CommonDataModel VTK::CommonExecutionModel
  sphnb)
add_test(NAME plugin_filter COMMAND SPHNeighborsTestDriver TestSPHNeighbors)
set_tests_properties(plugin_filter PROPERTIES TIMEOUT 120 LABELS plugin)

find_program(SPHNB_PVBATCH pvbatch)
if(NOT SPHNB_PVBATCH)
  message(STATUS "tests/plugin: pvbatch not found, ParaView tests not added")
  return()
endif()
find_program(SPHNB_XVFB_RUN xvfb-run)

set(plugin_so "$<TARGET_FILE:SPHNeighbors>")
set(here "${CMAKE_CURRENT_SOURCE_DIR}")
set(work "${CMAKE_CURRENT_BINARY_DIR}")

function(sphnb_pv_test name)
  add_test(NAME plugin_pv_${name}
    COMMAND ${SPHNB_PVBATCH} ${ARGN})
  set_tests_properties(plugin_pv_${name} PROPERTIES
    TIMEOUT 120 LABELS plugin SKIP_RETURN_CODE 77
    # Headless pvbatch: no X server needed (and none wanted) where nothing renders.
    ENVIRONMENT "DISPLAY=;PYTHONDONTWRITEBYTECODE=1")
endfunction()

foreach(case splishsplash dualsphysics trixiparticles)
  sphnb_pv_test(${case} ${here}/sph_readers.py --plugin ${plugin_so}
    --case ${case} --shared-data ${SPHNB_SHARED_DATA} --project-data ${PROJECT_SOURCE_DIR}/data
    --work ${work})
endforeach()
foreach(case csv vtp composite h5part)
  sphnb_pv_test(${case} ${here}/sph_readers.py --plugin ${plugin_so}
    --case ${case} --shared-data ${SPHNB_SHARED_DATA} --project-data ${PROJECT_SOURCE_DIR}/data
    --work ${work})
endforeach()
sphnb_pv_test(timeseries ${here}/sph_timeseries.py --plugin ${plugin_so} --work ${work})
sphnb_pv_test(point_sets ${here}/sph_point_sets.py --plugin ${plugin_so}
  --shared-data ${SPHNB_SHARED_DATA})
sphnb_pv_test(smoothing ${here}/sph_smoothing.py --plugin ${plugin_so}
  --shared-data ${SPHNB_SHARED_DATA} --work ${work}/smoothing)
sphnb_pv_test(periodic ${here}/sph_periodic.py --plugin ${plugin_so} --work ${work}/periodic)

# Auto-load through PV_PLUGIN_PATH: no LoadPlugin in the script.
add_test(NAME plugin_pv_plugin_path COMMAND ${SPHNB_PVBATCH} ${here}/sph_plugin_path.py)
set_tests_properties(plugin_pv_plugin_path PROPERTIES
  TIMEOUT 120 LABELS plugin
  ENVIRONMENT "DISPLAY=;PV_PLUGIN_PATH=$<TARGET_FILE_DIR:SPHNeighbors>")

if(SPHNB_XVFB_RUN)
  # xvfb-run -a -s "-screen 0 1280x1024x24" pvbatch ..., race-proofed.
  add_test(NAME plugin_pv_screenshot
    COMMAND ${here}/xvfb_pvbatch.sh ${here}/sph_screenshot.py --plugin ${plugin_so}
      --project-data ${PROJECT_SOURCE_DIR}/data --out ${work}/sph_screenshot.png)
  set_tests_properties(plugin_pv_screenshot PROPERTIES TIMEOUT 120 LABELS plugin)
else()
  message(STATUS "tests/plugin: xvfb-run not found, screenshot test not added")
endif()

# Process exit after GLSL searches (issue 12): pvbatch ending in sys.exit(0)
# five times, after deleting the proxy, and never deleting it; the issue's own
# script on a real frame; a pvserver whose pvpython client disconnects; the GUI
# under its own Xvfb closed by File > Exit and by the window's close button.
# exit_paths.py kills a hung ParaView itself (SIGKILL), before ctest's TIMEOUT.
find_program(SPHNB_PVPYTHON pvpython)
find_program(SPHNB_PVSERVER pvserver)
find_program(SPHNB_PARAVIEW paraview)
find_program(SPHNB_XVFB Xvfb)
set(exit_cases pvbatch-exit pvbatch-delete pvbatch-end pvbatch-frame)
if(SPHNB_PVPYTHON AND SPHNB_PVSERVER)
  list(APPEND exit_cases pvserver)
endif()
if(SPHNB_PARAVIEW AND SPHNB_XVFB)
  list(APPEND exit_cases gui-exit gui-close)
endif()
foreach(case IN LISTS exit_cases)
  set(runs 1)
  if(case STREQUAL "pvbatch-exit")
    set(runs 5)
  endif()
  add_test(NAME plugin_exit_${case} COMMAND ${SPHNB_SYSTEM_PYTHON} ${here}/exit_paths.py
    --case ${case} --plugin ${plugin_so} --csv ${PROJECT_SOURCE_DIR}/data/dam_break_10k.csv
    --shared-data ${SPHNB_SHARED_DATA} --work ${work}/exit_paths --runs ${runs}
    --pvbatch ${SPHNB_PVBATCH} --pvpython ${SPHNB_PVPYTHON} --pvserver ${SPHNB_PVSERVER}
    --paraview ${SPHNB_PARAVIEW})
  set_tests_properties(plugin_exit_${case} PROPERTIES TIMEOUT 300 LABELS plugin
    RESOURCE_LOCK sphnb_xvfb_displayfd
    SKIP_RETURN_CODE 77)
endforeach()
# The GUI with NeighborDefinition: the new properties shown, the particles
# coloured by the new counts (gui_smoothing.py, its own Xvfb).
if(SPHNB_PARAVIEW AND SPHNB_XVFB)
  add_test(NAME plugin_gui_smoothing COMMAND ${SPHNB_SYSTEM_PYTHON} ${here}/gui_smoothing.py
    --plugin ${plugin_so} --csv ${PROJECT_SOURCE_DIR}/data/dam_break_10k.csv
    --work ${work}/gui_smoothing --paraview ${SPHNB_PARAVIEW})
  set_tests_properties(plugin_gui_smoothing PROPERTIES TIMEOUT 300 LABELS plugin
    RESOURCE_LOCK sphnb_xvfb_displayfd
    SKIP_RETURN_CODE 77)
  # The GUI with a periodic box: data/generate.py's periodic lattice, every
  # particle the same count across the faces, lines to image points.
  add_test(NAME plugin_gui_periodic COMMAND ${SPHNB_SYSTEM_PYTHON} ${here}/gui_periodic.py
    --plugin ${plugin_so} --generate ${PROJECT_SOURCE_DIR}/data/generate.py
    --work ${work}/gui_periodic --paraview ${SPHNB_PARAVIEW})
  set_tests_properties(plugin_gui_periodic PROPERTIES TIMEOUT 300 LABELS plugin
    RESOURCE_LOCK sphnb_xvfb_displayfd
    SKIP_RETURN_CODE 77)
endif()

# MPI (issue 16): sph_mpi.py runs sph_parallel.py serially (the reference),
# then under mpirun -np 2 and -np 3, and from pvpython connected to
# mpirun -np 2 pvserver, each against it; it kills a hung ParaView with
# SIGKILL and skips (77) without mpirun or, for frames, without the data.
find_program(SPHNB_MPIRUN mpirun)
foreach(group bundled frames)
  add_test(NAME plugin_mpi_${group} COMMAND ${SPHNB_SYSTEM_PYTHON} ${here}/sph_mpi.py
    --group ${group} --pvbatch ${SPHNB_PVBATCH} --mpirun "${SPHNB_MPIRUN}"
    --pvserver "${SPHNB_PVSERVER}" --pvpython "${SPHNB_PVPYTHON}" --work ${work}/mpi
    -- --plugin ${plugin_so} --project-data ${PROJECT_SOURCE_DIR}/data
    --shared-data ${SPHNB_SHARED_DATA})
  set_tests_properties(plugin_mpi_${group} PROPERTIES
    TIMEOUT 300 LABELS "plugin;mpi" SKIP_RETURN_CODE 77)
endforeach()

# The README's picture of the parallel output (issue 16): scripts/parallel-picture.sh,
# xvfb-run + mpirun -np 2 pvbatch, written into the build folder (not docs/); the
# script checks that the PNG is drawn and shows both ranks' colours.
if(SPHNB_XVFB_RUN AND SPHNB_MPIRUN)
  add_test(NAME plugin_mpi_picture
    COMMAND sh ${PROJECT_SOURCE_DIR}/scripts/parallel-picture.sh 2 ${work}/parallel.png)
  set_tests_properties(plugin_mpi_picture PROPERTIES
    TIMEOUT 400 LABELS "plugin;mpi" ENVIRONMENT "BUILD_DIR=${CMAKE_BINARY_DIR}")
endif()
