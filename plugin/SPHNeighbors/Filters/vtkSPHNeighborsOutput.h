/*
 * vtkSPHNeighborsOutput: the vtkPolyData that vtkSPHNeighbors outputs
 * (private to the filter library, not installed).
 *
 * Phases, in the order the filter calls them (progress 0.8 - 1):
 *   1. counts     NeighborCount (int when every count fits, else vtkIdType),
 *                 the active point scalars
 *   2. vertices   one vertex cell per point (GenerateVertices): offsets and
 *                 connectivity filled directly, handed to vtkCellArray::SetData
 *   3. lines      one line cell per pair (GenerateLines): offsets 0, 2, 4, ...
 *                 filled directly; with 32-bit storage (every index fits) the
 *                 library's pair list (i, j), i < j, is the connectivity bit
 *                 for bit: the block is taken from the context
 *                 (sphnb_take_output) and adopted by the array without a copy
 *                 (freed by VTK with free(), through a map from the data
 *                 pointer to its block); otherwise the pairs are copied
 *   4. direction  NeighborDirection (per-particle definitions): which kernels
 *                 hold each line's pair, 0 on vertex cells
 *   4b. images    periodic boxes (AddImages): a line whose pair lies across a
 *                 face ends at an image of its second point, appended after
 *                 the points (one per particle and shift), DUPLICATEPOINT in
 *                 vtkGhostType, "ImageOf" the particle it images; in parallel
 *                 after the halo points too, and the lines across faces
 *                 between two ranks are drawn like the others (one rank
 *                 unflagged)
 *   5. figures    field data: radius, backend, timings and their split, pairs;
 *                 in parallel the rank's halo figures, also in the log
 * In parallel 1-3 are the halo's (vtkSPHNeighborsHalo::BuildOutput: own
 * points, the halo points the lines use, ghost flags). The loops of 1-3 run
 * through vtkSMPTools::For (chunks of 2^20 items; abort and progress are
 * checked between chunks, on the thread that runs the filter only).
 */
#ifndef vtkSPHNeighborsOutput_h
#define vtkSPHNeighborsOutput_h

#include "vtkType.h"

#include "sphnb/sphnb.h"

#include <chrono>
#include <string>
#include <vector>

class vtkAlgorithm;
class vtkFieldData;
class vtkPolyData;
class vtkSPHNeighborsHalo;

class vtkSPHNeighborsOutput
{
public:
  using Clock = std::chrono::steady_clock;

  /** When 1 and 2 ended, for the phase split. */
  struct Stamps
  {
    Clock::time_point Counts;
    Clock::time_point Vertices;
  };

  /**
   * 1-4 on one rank: `n` points (already in `output`), the result `res` of
   * `ctx` (whose pair block may be taken). False when `self` was aborted.
   * `threads` > 0 limits the SMP loops to that many threads.
   */
  static bool Build(vtkAlgorithm* self, sphnb_context* ctx, const sphnb_result* res, vtkIdType n,
    bool vertices, bool lines, int threads, vtkPolyData* output, Stamps& stamps);

  /**
   * 1-4 in parallel, through `halo` (collective: the counts go back to their
   * owners). `setOf` becomes the set of each output point; `drawn` = the
   * lines not flagged ghost. False when `self` was aborted.
   */
  static bool BuildParallel(vtkAlgorithm* self, vtkSPHNeighborsHalo& halo,
    const sphnb_result* res, vtkIdType n, bool vertices, bool lines, std::vector<int>& setOf,
    vtkPolyData* output, vtkIdType& drawn, Stamps& stamps);

  /**
   * 4b. `images` (result->pair_images of the pairs drawn, one per line of
   * `output`): the lines across a face redrawn to image points of their
   * second end, at x_j - k L, appended after the output's points (in
   * parallel the own and the halo points) with their point data; the points
   * before them keep their ghost flags.
   */
  static void AddImages(vtkPolyData* output, const uint8_t* images, const double box[6],
    unsigned axes);

  /**
   * In parallel the drawn lines are the pairs with an own first end (index
   * < n), in order: `perPair` (one byte a pair of `res`, e.g. its flags or
   * images) for those lines.
   */
  static std::vector<uint8_t> DrawnLineBytes(
    const sphnb_result* res, const uint8_t* perPair, vtkIdType n);

  /** 5. The execution's figures; `stamps` are the 8 phase boundaries (7 phases). */
  struct Figures
  {
    double Radius;
    std::string RadiusSource;
    std::string Backend;
    std::string BackendReason;
    double SearchSeconds;
    double FilterSeconds;
    Clock::time_point Phases[8];
    vtkIdType Drawn;
  };
  static void AddFigures(vtkFieldData* fd, const Figures& figures);

  /** 5. The rank's halo figures (field data and one log line). */
  static void AddHaloFigures(vtkFieldData* fd, vtkSPHNeighborsHalo& halo, double haloSeconds,
    vtkIdType own, vtkIdType drawn);
};

#endif
