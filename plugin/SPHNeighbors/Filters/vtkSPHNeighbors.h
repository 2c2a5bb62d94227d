/**
 * @class   vtkSPHNeighbors
 * @brief   fixed-radius neighbour search of SPH particles (sphnb library)
 *
 * vtkSPHNeighbors finds, for every point of its input, the other points
 * within a fixed radius r (|xi - xj| <= r, evaluated in double precision on
 * the input coordinates; a point is never its own neighbour). The search
 * itself is done by the sphnb C library (CPU grid or GLSL backend).
 *
 * Input: one or several (AddInputConnection) vtkPointSet (vtkPolyData,
 * vtkUnstructuredGrid, ...) or composite data sets whose leaves are point
 * sets; the points of all leaves of all inputs are appended, leaf after leaf
 * in iteration order.
 *
 * Point sets (PointSets): by default all points are one set and every pair
 * within r is found. POINT_SETS_BLOCKS makes each block (a leaf of a
 * multiblock, a partitioned data set, or an input connection) a set with
 * the id 0, 1, ... in input order; POINT_SETS_ARRAY makes each value of an
 * integer point array (SetIdArray, e.g. DualSPHysics' Type or Mk) a set whose
 * id is that value. ActivePairs says which (query set, candidate set)
 * combinations are searched: "Auto" (default) searches all of them except
 * boundary -> boundary when at least one set is boundary and one is not (a
 * set is boundary when its block name contains "bound", any case, or when
 * all its particles have DualSPHysics Type 0 or 1, fixed or moving
 * boundary), "All" every combination, or a list "q:c, q:c, ..." of set ids
 * (* = every set). MaskArray takes particles out: 0 = neither query nor
 * candidate. NeighborCount then counts, for each particle, its neighbours j
 * with i -> j active (0 for an inactive particle), and the lines are the
 * pairs active in at least one direction. The output gets "PointSet" (int,
 * each particle's set id) and field data "SPHNeighborsSetIds",
 * "SPHNeighborsSetNames", "SPHNeighborsSetBoundary",
 * "SPHNeighborsActivePairs" (the (query, candidate) combinations searched)
 * and "SPHNeighborsActivePairsSource"; a summary goes to the log (vtkLog
 * INFO; a warning when ActivePairs names ids that match no set).
 *
 * Output: a vtkPolyData with the input points in their order (the input's
 * vtkPoints are shared, not copied, for a single point set), every input
 * point-data array (arrays common to all leaves for composite input) and
 * field-data array passed through, and
 *   - "NeighborCount": number of neighbours of each point, the active
 *     point scalars;
 *   - one vertex cell per point (GenerateVertices, default on) so that the
 *     particles render in every representation;
 *   - one line cell (i, j), i < j, per unordered neighbour pair, in the
 *     search's own order (the library's default: not sorted, which the
 *     search skips; the same for every thread count) (GenerateLines, default on;
 *     off = counts only: no pair list is ever built);
 *   - field data "SPHNeighborsRadius", "SPHNeighborsRadiusSource",
 *     "SPHNeighborsBackend", "SPHNeighborsSearchSeconds" (the library's own
 *     timing), "SPHNeighborsFilterSeconds" (whole RequestData) and
 *     "SPHNeighborsPairCount".
 *
 * Radius: a positive Radius is used exactly. Radius = 0 chooses it from the
 * data: SupportFactor times the largest value of a smoothing-length array
 * (SmoothingLengthArray, or the first point array named h, H, hsml, Hsml,
 * HSML, FLUID_h, SmoothingLength, smoothing_length, smoothingLength,
 * SmoothingLengths, smoothing_lengths), else twice the median nearest-
 * neighbour distance of a sample of the points. The choice is reported
 * through vtkLog (INFO: the terminal and ParaView's Log Viewer, not the
 * Output window's warnings) and field data.
 * Where h varies the largest h is used: the neighbour definition stays one
 * fixed radius, unless NeighborDefinition says otherwise.
 *
 * Per-particle smoothing lengths (NeighborDefinition other than
 * DEFINITION_FIXED_RADIUS): each particle has its own kernel radius
 * R_i = SupportFactor * h_i from the smoothing-length array (found as for
 * Radius 0), and j is a neighbour of i when d <= R_i (Gather), d <= R_j
 * (Scatter), either (Symmetric) or d <= (R_i + R_j) / 2 (Mean), exactly in
 * double; Radius is not used. NeighborCount counts under the definition;
 * the lines are the unordered pairs related in at least one direction, each
 * once, with the cell array "NeighborDirection" (1: j in i's kernel, 2: i in
 * j's, 3: both; 0 on vertex cells). StrictInequality makes every comparison
 * strict (<), with a fixed radius too.
 *
 * In parallel (a Controller with more than one process, by default the
 * global controller, and a request for more than one piece: pvbatch or
 * pvserver under mpirun), each rank also
 * searches the particles of the other ranks within the radius of its own
 * (the halo), so that NeighborCount of every owned point is the serial
 * count. The output of a rank is its own points in their order, then the
 * halo points its lines use, flagged DUPLICATEPOINT in the point array
 * vtkGhostType; every pair is one line not flagged DUPLICATECELL (the cell
 * vtkGhostType) on exactly one rank, so that statistics and gathered
 * results count it once; the point GlobalIds are kept, or generated
 * (GlobalPointIds) when absent. Radius 0 takes the largest h of all ranks;
 * without h, the spacing estimate samples the points whose GlobalId is one
 * of the serial samples' indices and finds their nearest neighbours among
 * all ranks' points: the serial value when the GlobalIds follow the serial
 * order (an index partition, one rank holding all points), the same estimate
 * over other samples otherwise. Point sets are agreed over all ranks.
 *
 * Errors (non-finite positions, an invalid radius, output too large,
 * backend unavailable) are reported through vtkErrorMacro with the library's
 * message; the output is then empty. Progress is reported per search phase
 * and AbortExecute is honoured during the search and while building the
 * output.
 */

#ifndef vtkSPHNeighbors_h
#define vtkSPHNeighbors_h

#include "SPHNeighborsFiltersModule.h" // for export macro
#include "vtkPolyDataAlgorithm.h"

#include <cstddef> // for size_t

class vtkMultiProcessController;

class SPHNEIGHBORSFILTERS_EXPORT vtkSPHNeighbors : public vtkPolyDataAlgorithm
{
public:
  static vtkSPHNeighbors* New();
  vtkTypeMacro(vtkSPHNeighbors, vtkPolyDataAlgorithm);
  void PrintSelf(ostream& os, vtkIndent indent) override;

  /** Backends; the values match sphnb_backend. */
  enum BackendType
  {
    BACKEND_AUTO = 0,
    BACKEND_CPU = 1,
    BACKEND_GLSL = 2
  };

  ///@{
  /**
   * Search radius r. 0 (the default) chooses it from the data (see the class
   * description). Negative values are clamped to 0.
   */
  vtkSetClampMacro(Radius, double, 0.0, VTK_DOUBLE_MAX);
  vtkGetMacro(Radius, double);
  ///@}

  ///@{
  /**
   * Name of the point array holding the smoothing length h, used when
   * Radius is 0. Empty (the default), "None" or "Auto": look for the usual
   * names (h, H, hsml, FLUID_h, SmoothingLength, ...).
   */
  vtkSetStringMacro(SmoothingLengthArray);
  vtkGetStringMacro(SmoothingLengthArray);
  ///@}

  ///@{
  /**
   * Radius = SupportFactor * max(h) when the radius comes from a smoothing
   * length (default 2: the support 2h of the common kernels).
   */
  vtkSetClampMacro(SupportFactor, double, 1e-6, 1e6);
  vtkGetMacro(SupportFactor, double);
  ///@}

  enum NeighborDefinitionType
  {
    DEFINITION_FIXED_RADIUS = 0,
    DEFINITION_GATHER = 1,
    DEFINITION_SCATTER = 2,
    DEFINITION_SYMMETRIC = 3,
    DEFINITION_MEAN = 4
  };

  ///@{
  /**
   * Which particles are neighbours: DEFINITION_FIXED_RADIUS (the default, one
   * radius for all), or with per-particle kernel radii R = SupportFactor * h:
   * DEFINITION_GATHER, _SCATTER, _SYMMETRIC or _MEAN (see the class
   * description).
   */
  vtkSetClampMacro(NeighborDefinition, int, DEFINITION_FIXED_RADIUS, DEFINITION_MEAN);
  vtkGetMacro(NeighborDefinition, int);
  ///@}

  ///@{
  /**
   * Strict inequality: neighbours at a distance < r (or < R) instead of <=
   * (SWIFT, Gadget-2, Phantom and pysph test strictly). Default off.
   */
  vtkSetMacro(StrictInequality, vtkTypeBool);
  vtkGetMacro(StrictInequality, vtkTypeBool);
  vtkBooleanMacro(StrictInequality, vtkTypeBool);
  ///@}

  ///@{
  /**
   * Periodic box: which axes are periodic (x y z, each 0 or 1; default none)
   * and the box (xmin xmax ymin ymax zmin zmax; all 0, the default, takes the
   * input's bounds). Pairs across a face count (the nearest image, exact);
   * such a pair is drawn to an image point of its second particle, appended
   * after the input's points, flagged DUPLICATEPOINT in vtkGhostType, with
   * "ImageOf" naming the particle it images, so that no line crosses the
   * box. On several ranks the halo reaches across the faces (the default
   * box is then the bounds of all ranks' points): the serial answer.
   */
  vtkSetVector3Macro(PeriodicAxes, int);
  vtkGetVector3Macro(PeriodicAxes, int);
  vtkSetVector6Macro(PeriodicBox, double);
  vtkGetVector6Macro(PeriodicBox, double);
  ///@}

  ///@{
  /**
   * Backend: BACKEND_AUTO (default; the library picks the fastest available),
   * BACKEND_CPU or BACKEND_GLSL.
   */
  vtkSetClampMacro(Backend, int, BACKEND_AUTO, BACKEND_GLSL);
  vtkGetMacro(Backend, int);
  void SetBackendToAuto() { this->SetBackend(BACKEND_AUTO); }
  void SetBackendToCPU() { this->SetBackend(BACKEND_CPU); }
  void SetBackendToGLSL() { this->SetBackend(BACKEND_GLSL); }
  ///@}

  /** How the input is divided into point sets. */
  enum PointSetsType
  {
    POINT_SETS_ALL = 0,    ///< all points are one set (every pair searched)
    POINT_SETS_BLOCKS = 1, ///< one set per block / input, ids 0, 1, ...
    POINT_SETS_ARRAY = 2   ///< one set per value of SetIdArray
  };

  ///@{
  /**
   * POINT_SETS_ALL (default), POINT_SETS_BLOCKS or POINT_SETS_ARRAY.
   */
  vtkSetClampMacro(PointSets, int, POINT_SETS_ALL, POINT_SETS_ARRAY);
  vtkGetMacro(PointSets, int);
  void SetPointSetsToAll() { this->SetPointSets(POINT_SETS_ALL); }
  void SetPointSetsToBlocks() { this->SetPointSets(POINT_SETS_BLOCKS); }
  void SetPointSetsToArray() { this->SetPointSets(POINT_SETS_ARRAY); }
  ///@}

  ///@{
  /**
   * Integer point array whose values are the set ids (POINT_SETS_ARRAY).
   * Empty (the default), "None" or "Auto": the first one-component integer
   * point array named Type, ParticleType, Mk or PointSet (any case).
   */
  vtkSetStringMacro(SetIdArray);
  vtkGetStringMacro(SetIdArray);
  ///@}

  ///@{
  /**
   * The (query set, candidate set) combinations searched: "Auto" or empty
   * (default: all but boundary -> boundary when the data says which sets are
   * boundary), "All", or "q:c, q:c, ..." with set ids (* = every set).
   */
  vtkSetStringMacro(ActivePairs);
  vtkGetStringMacro(ActivePairs);
  ///@}

  ///@{
  /**
   * Point array; particles where it is 0 are neither queries nor
   * candidates (count 0, nobody's neighbour). Empty or "None" (default):
   * every particle is active.
   */
  vtkSetStringMacro(MaskArray);
  vtkGetStringMacro(MaskArray);
  ///@}

  ///@{
  /**
   * Worker threads of the CPU backend; 0 (default) = one per processor.
   */
  vtkSetClampMacro(NumberOfThreads, int, 0, 4096);
  vtkGetMacro(NumberOfThreads, int);
  ///@}

  ///@{
  /**
   * One line cell per unordered neighbour pair (default on). Off: only
   * NeighborCount is computed and no pair list is built.
   */
  vtkSetMacro(GenerateLines, vtkTypeBool);
  vtkGetMacro(GenerateLines, vtkTypeBool);
  vtkBooleanMacro(GenerateLines, vtkTypeBool);
  ///@}

  ///@{
  /**
   * One vertex cell per point (default on), so the particles are drawn.
   */
  vtkSetMacro(GenerateVertices, vtkTypeBool);
  vtkGetMacro(GenerateVertices, vtkTypeBool);
  vtkBooleanMacro(GenerateVertices, vtkTypeBool);
  ///@}

  ///@{
  /**
   * Points sampled to estimate the particle spacing when no smoothing
   * length is available (default 2000).
   */
  vtkSetClampMacro(SpacingSampleSize, int, 1, VTK_INT_MAX);
  vtkGetMacro(SpacingSampleSize, int);
  ///@}

  ///@{
  /**
   * The controller of the parallel search (default: the global controller).
   * With more than one process the ranks exchange halo particles (see the
   * class description); nullptr or one process searches this piece alone.
   */
  virtual void SetController(vtkMultiProcessController*);
  vtkGetObjectMacro(Controller, vtkMultiProcessController);
  ///@}

  ///@{
  /**
   * What the last execution used: the radius, where it came from, the
   * backend that ran, the library's search time and the whole RequestData
   * time in seconds, and the number of unordered pairs.
   */
  vtkGetMacro(UsedRadius, double);
  const char* GetUsedRadiusSource() const;
  const char* GetUsedBackend() const;
  vtkGetMacro(SearchSeconds, double);
  vtkGetMacro(FilterSeconds, double);
  vtkGetMacro(PairCount, vtkIdType);
  ///@}

  /**
   * Read-only view of integers the filter keeps (valid until its next
   * execution or its destruction): begin() / end() / size() / operator[],
   * compares equal to any container of the same values and converts to one
   * (e.g. std::vector<int>).
   */
  class IntValues
  {
  public:
    IntValues(const int* values, size_t count)
      : Values(values)
      , Count(count)
    {
    }
    const int* begin() const { return this->Values; }
    const int* end() const { return this->Values + this->Count; }
    size_t size() const { return this->Count; }
    bool empty() const { return this->Count == 0; }
    int operator[](size_t k) const { return this->Values[k]; }
    template <typename Container>
    bool operator==(const Container& other) const
    {
      if (static_cast<size_t>(other.size()) != this->Count)
      {
        return false;
      }
      size_t k = 0;
      for (const auto& v : other)
      {
        if (!(v == this->Values[k++]))
        {
          return false;
        }
      }
      return true;
    }
    template <typename Container>
    bool operator!=(const Container& other) const
    {
      return !(*this == other);
    }
    template <typename Container>
    operator Container() const
    {
      return Container(this->begin(), this->end());
    }

  private:
    const int* Values;
    size_t Count;
  };

  ///@{
  /**
   * The point sets of the last execution (their ids) and the combinations
   * searched, two ids (query, candidate) per combination.
   */
  IntValues GetUsedSetIds() const;
  IntValues GetUsedActivePairs() const;
  ///@}

protected:
  vtkSPHNeighbors();
  ~vtkSPHNeighbors() override;

  int FillInputPortInformation(int port, vtkInformation* info) override;
  int RequestData(vtkInformation*, vtkInformationVector**, vtkInformationVector*) override;

  double Radius;
  char* SmoothingLengthArray;
  double SupportFactor;
  int NeighborDefinition;
  vtkTypeBool StrictInequality;
  int PeriodicAxes[3];
  double PeriodicBox[6];
  int Backend;
  int NumberOfThreads;
  vtkTypeBool GenerateLines;
  vtkTypeBool GenerateVertices;
  int SpacingSampleSize;
  int PointSets;
  char* SetIdArray;
  char* ActivePairs;
  char* MaskArray;
  vtkMultiProcessController* Controller;

  double UsedRadius;
  double SearchSeconds;
  double FilterSeconds;
  vtkIdType PairCount;

private:
  vtkSPHNeighbors(const vtkSPHNeighbors&) = delete;
  void operator=(const vtkSPHNeighbors&) = delete;

  // The sphnb context and what the last execution used (radius source,
  // backend, set ids, active pairs): vtkSPHNeighbors.cxx.
  struct Internals;
  Internals* Internal;
};

#endif
