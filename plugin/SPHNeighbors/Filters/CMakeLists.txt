vtk_module_add_module(SPHNB::SPHNeighborsFilters
  CLASSES vtkSPHNeighbors
  # Private helpers, one per job of the filter (each names its phases at its
  # top); not wrapped, not exported, not installed.
  SOURCES
    vtkSPHNeighborsHalo.cxx      # the parallel halo step
    vtkSPHNeighborsInput.cxx     # gathering leaves / inputs into points + point data
    vtkSPHNeighborsOutput.cxx    # counts, vertices, lines, zero-copy pair adoption
    vtkSPHNeighborsPointSets.cxx # point-set planning, DualSPHysics heuristics, activation table
    vtkSPHNeighborsRadius.cxx    # smoothing-length lookup, spacing estimate
  PRIVATE_HEADERS
    vtkSPHNeighborsHalo.h
    vtkSPHNeighborsInput.h
    vtkSPHNeighborsOutput.h
    vtkSPHNeighborsPointSets.h
    vtkSPHNeighborsRadius.h)
# The in-tree C library; PRIVATE: consumers of the filter never see sphnb.h.
vtk_module_link(SPHNB::SPHNeighborsFilters PRIVATE sphnb)
vtk_module_compile_options(SPHNB::SPHNeighborsFilters PRIVATE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
