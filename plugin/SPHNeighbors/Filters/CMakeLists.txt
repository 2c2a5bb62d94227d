vtk_module_add_module(SPHNB::SPHNeighborsFilters
  CLASSES vtkSPHNeighbors
  # The parallel halo step; a private helper, not installed.
  SOURCES vtkSPHNeighborsHalo.cxx
  PRIVATE_HEADERS vtkSPHNeighborsHalo.h)
# The in-tree C library; PRIVATE: consumers of the filter never see sphnb.h.
vtk_module_link(SPHNB::SPHNeighborsFilters PRIVATE sphnb)
vtk_module_compile_options(SPHNB::SPHNeighborsFilters PRIVATE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
