# plugin/: the VTK filter vtkSPHNeighbors (a VTK module) and the ParaView 5.11
# plugin "SPH Neighbors" that wraps it. Layout of ParaView's
# Examples/Plugins/ElevationFilter:
#
#   SPHNeighbors/paraview.plugin      plugin description (scanned below)
#   SPHNeighbors/CMakeLists.txt       paraview_add_plugin(... MODULES ... SERVER_MANAGER_XML ...)
#   SPHNeighbors/SPHNeighbors.xml     the server-manager proxy (properties, docs, hints)
#   SPHNeighbors/Filters/             the VTK module: vtk.module + vtkSPHNeighbors.{h,cxx}
#   scripts/                          pvbatch scripts (main job)
#
# Built against the VTK 9.2 that ParaView 5.11 bundles (Debian paraview-dev).
# Output: <build>/lib/paraview-5.11/plugins/SPHNeighbors/SPHNeighbors.so next to
# the filter library; point PV_PLUGIN_PATH at that folder.

enable_language(CXX)
set(CMAKE_CXX_STANDARD 11)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

# Named components only: a bare find_package(ParaView) looks for every
# third-party library ParaView was built with and fails on Debian.
find_package(ParaView 5.11 QUIET
  COMPONENTS RemotingCore RemotingServerManager VTKExtensionsCore)
if(NOT ParaView_FOUND)
  message(WARNING
    "ParaView 5.11 (Debian paraview-dev) not found: the SPH Neighbors plugin "
    "is not built. Install it (scripts/install-deps.sh) or configure with "
    "-DSPHNB_WITH_PLUGIN=OFF to silence this warning.")
  return()
endif()

# The plugin and the filter library must be shared objects pvbatch can load.
if(NOT BUILD_SHARED_LIBS)
  message(FATAL_ERROR "SPHNB_WITH_PLUGIN needs BUILD_SHARED_LIBS=ON")
endif()

set(SPHNB_PARAVIEW_PLUGIN_SUBDIR "${CMAKE_INSTALL_LIBDIR}/paraview-${ParaView_VERSION_MAJOR}.${ParaView_VERSION_MINOR}/plugins")

paraview_plugin_scan(
  PLUGIN_FILES     "${CMAKE_CURRENT_SOURCE_DIR}/SPHNeighbors/paraview.plugin"
  ENABLE_BY_DEFAULT ON
  HIDE_PLUGINS_FROM_CACHE ON
  PROVIDES_PLUGINS sphnb_plugins
  REQUIRES_MODULES sphnb_plugin_required_modules)

foreach(module IN LISTS sphnb_plugin_required_modules)
  if(NOT TARGET "${module}")
    message(FATAL_ERROR "SPH Neighbors plugin: ParaView module ${module} not found")
  endif()
endforeach()

paraview_plugin_build(
  RUNTIME_DESTINATION "${CMAKE_INSTALL_BINDIR}"
  LIBRARY_DESTINATION "${CMAKE_INSTALL_LIBDIR}"
  LIBRARY_SUBDIRECTORY "paraview-${ParaView_VERSION_MAJOR}.${ParaView_VERSION_MINOR}/plugins"
  HEADERS_DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}/sphnb/vtk"
  PLUGINS_FILE_NAME "sphnb.plugins.xml"
  DISABLE_XML_DOCUMENTATION ON
  PLUGINS ${sphnb_plugins})

# Where the built plugin lies, for tests and the main job.
set(SPHNB_PLUGIN_DIR "${CMAKE_BINARY_DIR}/${SPHNB_PARAVIEW_PLUGIN_SUBDIR}/SPHNeighbors"
  CACHE INTERNAL "Folder of the built SPHNeighbors ParaView plugin")
set(SPHNB_PLUGIN_FILE "${SPHNB_PLUGIN_DIR}/SPHNeighbors.so"
  CACHE INTERNAL "The built SPHNeighbors ParaView plugin")
