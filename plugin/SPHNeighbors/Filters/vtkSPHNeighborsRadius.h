/*
 * vtkSPHNeighborsRadius: the search radius of vtkSPHNeighbors (private to the
 * filter library, not installed).
 *
 * Phases, in the order the filter calls them (in parallel every rank takes
 * part in every reduction, with or without points, and reaches the same
 * radius; rank 0 reports it):
 *   1. h lookup   the smoothing-length array: SmoothingLengthArray, else the
 *                 first point array named h, H, hsml, FLUID_h,
 *                 SmoothingLength, ... (exact name first, then any case)
 *   2. radius     a positive Radius is used as it is; Radius 0 takes
 *                 SupportFactor x the largest h (over all ranks), else
 *   3. spacing    2 x the median nearest-neighbour distance of a sample of
 *                 the points (MedianSpacing: cells of a size c around the
 *                 samples, binned in one pass; a neighbour within c is exact,
 *                 c doubles until more than half the samples are resolved).
 *                 In parallel the samples are those whose GlobalId is a
 *                 serial sample's index and their neighbours are found among
 *                 all ranks' points through a halo of reach c
 *   4. kernels    per-particle definitions: the largest R = SupportFactor x h
 *                 of all ranks (the halo's reach), and each searched
 *                 particle's h once the halo has brought its own along
 * The choice goes to the log (vtkLog INFO) and to the output's field data.
 */
#ifndef vtkSPHNeighborsRadius_h
#define vtkSPHNeighborsRadius_h

#include "vtkType.h"

#include "sphnb/sphnb.h"

#include <string>
#include <vector>

class vtkDataArray;
class vtkDataSetAttributes;
class vtkPoints;
class vtkSPHNeighbors;
class vtkSPHNeighborsHalo;

class vtkSPHNeighborsRadius
{
public:
  /** 1. The smoothing-length array of `pd` (warns about a named one that is unusable). */
  static vtkDataArray* FindSmoothingLength(vtkSPHNeighbors* self, vtkDataSetAttributes* pd);

  /**
   * 2, 3. The radius of Radius 0 from the own `pos` / `points` / `pd` (and,
   * with `halo`, every rank's: collective). False after an error reported
   * on `self` (every sampled particle coincides with another).
   */
  static bool Choose(vtkSPHNeighbors* self, const sphnb_positions& pos, vtkPoints* points,
    vtkDataSetAttributes* pd, vtkSPHNeighborsHalo* halo, double& radius, std::string& source);

  /**
   * 4. The smoothing-length array of the `n` own points for a per-particle
   * definition; false after an error reported on `self` (none found).
   */
  static bool KernelArray(
    vtkSPHNeighbors* self, vtkDataSetAttributes* pd, vtkIdType n, vtkDataArray*& h);

  /** 4. The largest R over all ranks (collective with `halo`): the search reach. */
  static void LargestKernel(vtkSPHNeighbors* self, vtkDataArray* h, vtkSPHNeighborsHalo* halo,
    double& radius, std::string& source);

  /** 4. The h of the `count` searched particles of `pd` (empty when it has none). */
  static void SmoothingLengths(
    vtkSPHNeighbors* self, vtkDataSetAttributes* pd, size_t count, std::vector<double>& h);
};

#endif
