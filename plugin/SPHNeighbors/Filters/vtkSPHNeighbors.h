/**
 * @class   vtkSPHNeighbors
 * @brief   fixed-radius neighbour search of SPH particles (sphnb library)
 *
 * vtkSPHNeighbors finds, for every point of its input, the other points
 * within a fixed radius r (|xi - xj| <= r, evaluated in double precision on
 * the input coordinates; a point is never its own neighbour). The search
 * itself is done by the sphnb C library (CPU grid or GLSL backend).
 *
 * Input: any vtkPointSet (vtkPolyData, vtkUnstructuredGrid, ...) or a
 * composite data set whose leaves are point sets; all points of all leaves
 * are searched as one set, leaf after leaf in iteration order.
 *
 * Output: a vtkPolyData with the input points in their order (the input's
 * vtkPoints are shared, not copied, for a single point set), every input
 * point-data array (arrays common to all leaves for composite input) and
 * field-data array passed through, and
 *   - "NeighborCount": number of neighbours of each point, the active
 *     point scalars;
 *   - one vertex cell per point (GenerateVertices, default on) so that the
 *     particles render in every representation;
 *   - one line cell (i, j), i < j, per unordered neighbour pair, sorted by
 *     i then j (GenerateLines, default on; off = counts only: no pair list
 *     is ever built);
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
 * through vtkWarningMacro (the Output window in ParaView) and field data.
 * Where h varies the largest h is used: the neighbour definition stays one
 * fixed radius.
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

#include <string> // for std::string

class vtkPoints;
struct sphnb_positions;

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
   * What the last execution used: the radius, where it came from, the
   * backend that ran, the library's search time and the whole RequestData
   * time in seconds, and the number of unordered pairs.
   */
  vtkGetMacro(UsedRadius, double);
  const char* GetUsedRadiusSource() const { return this->UsedRadiusSource.c_str(); }
  const char* GetUsedBackend() const { return this->UsedBackend.c_str(); }
  vtkGetMacro(SearchSeconds, double);
  vtkGetMacro(FilterSeconds, double);
  vtkGetMacro(PairCount, vtkIdType);
  ///@}

protected:
  vtkSPHNeighbors();
  ~vtkSPHNeighbors() override;

  int FillInputPortInformation(int port, vtkInformation* info) override;
  int RequestData(vtkInformation*, vtkInformationVector**, vtkInformationVector*) override;

  double Radius;
  char* SmoothingLengthArray;
  double SupportFactor;
  int Backend;
  int NumberOfThreads;
  vtkTypeBool GenerateLines;
  vtkTypeBool GenerateVertices;
  int SpacingSampleSize;

  double UsedRadius;
  std::string UsedRadiusSource;
  std::string UsedBackend;
  double SearchSeconds;
  double FilterSeconds;
  vtkIdType PairCount;

private:
  vtkSPHNeighbors(const vtkSPHNeighbors&) = delete;
  void operator=(const vtkSPHNeighbors&) = delete;

  struct Internals;
  Internals* Internal;

  bool ChooseRadius(const sphnb_positions& pos, vtkDataSetAttributes* pointData, double& radius,
    std::string& source);
};

#endif
