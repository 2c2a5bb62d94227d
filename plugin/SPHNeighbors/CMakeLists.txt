paraview_add_plugin(SPHNeighbors
  VERSION "${PROJECT_VERSION}"
  MODULES SPHNB::SPHNeighborsFilters
  MODULE_FILES "${CMAKE_CURRENT_SOURCE_DIR}/Filters/vtk.module"
  SERVER_MANAGER_XML SPHNeighbors.xml)
