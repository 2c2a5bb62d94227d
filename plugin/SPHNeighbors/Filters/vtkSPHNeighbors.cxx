/*
 * vtkSPHNeighbors: the VTK face of the sphnb library. RequestData is the
 * sequence of its phases, each done by a helper named after it (private to
 * the filter library; each names its own phases at its top):
 *
 *   1. gather   vtkSPHNeighborsInput: the leaves of every input connection
 *               (composite data sets walked depth first), one point set in
 *               place (its vtkPoints shared with the output and handed to
 *               sphnb without a copy when float or double), several
 *               appended into one vtkPoints / vtkPointData          [0]
 *   2. radius   vtkSPHNeighborsRadius: Radius, else SupportFactor x max(h),
 *               else 2 x the median nearest-neighbour distance of a sample;
 *               per-particle definitions: the largest R = SupportFactor x h
 *   3. sets     vtkSPHNeighborsPointSets: one set, one per block or one per
 *               value of SetIdArray; which are boundary (block name,
 *               DualSPHysics Type 0/1); the activation table from
 *               ActivePairs (sphnb_parse_table); the mask from MaskArray
 *   4. halo     on N > 1 ranks only, vtkSPHNeighborsHalo: GlobalIds, the
 *               radius and the sets agreed over all ranks, then the
 *               particles of other ranks within the radius appended after
 *               the own ones; every failure until the search is done is
 *               voted on, so that all ranks stop together
 *   5. search   sphnb_search (COUNTS, plus PAIRS when GenerateLines), or
 *               sphnb_search_labelled when a combination is off or a mask
 *               is set (the library groups the sets and gives the results
 *               in the output's order); its phases reported through the
 *               library's progress callback, which also carries the abort
 *               request back                                   [0.02 - 0.8]
 *   6. output   vtkSPHNeighborsOutput: NeighborCount, vertex cells, line
 *               cells (the pair block adopted as connectivity without a copy,
 *               sphnb_take_output); in parallel the halo's: own points, the
 *               halo points the lines use, ghost flags          [0.8 - 1]
 *   7. figures  field data (radius, backend, timings, pairs, halo), the
 *               point sets' arrays and summary
 * The sphnb context is kept between executions (so a GLSL context is set
 * up once) and its result memory is released after every execution.
 */
#include "vtkSPHNeighbors.h"

#include "vtkDataSetAttributes.h"
#include "vtkFieldData.h"
#include "vtkInformation.h"
#include "vtkInformationVector.h"
#include "vtkMultiProcessController.h"
#include "vtkNew.h"
#include "vtkObjectFactory.h"
#include "vtkPointData.h"
#include "vtkPointSet.h"
#include "vtkPoints.h"
#include "vtkPolyData.h"
#include "vtkSPHNeighborsHalo.h"
#include "vtkSPHNeighborsInput.h"
#include "vtkSPHNeighborsOutput.h"
#include "vtkSPHNeighborsPointSets.h"
#include "vtkSPHNeighborsRadius.h"
#include "vtkSmartPointer.h"
#include "vtkStreamingDemandDrivenPipeline.h"
#include "vtkUnsignedCharArray.h"

#include "sphnb/sphnb.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

vtkStandardNewMacro(vtkSPHNeighbors);
vtkCxxSetObjectMacro(vtkSPHNeighbors, Controller, vtkMultiProcessController);

// The sphnb context, kept between executions (it allocates with malloc /
// free, the default, so a pair block taken from it is freed with free()),
// and what the last execution used.
struct vtkSPHNeighbors::Internals
{
  sphnb_context* Context = nullptr;
  int ContextBackend = -1;
  int ContextThreads = -1;
  std::string UsedRadiusSource;
  std::string UsedBackend;
  std::vector<int> UsedSetIds;
  std::vector<int> UsedActivePairs;
  ~Internals() { sphnb_destroy(this->Context); }
};

namespace
{
// Progress of the search maps onto [SearchBegin, SearchEnd] of the filter's.
constexpr double SearchBegin = 0.02;
constexpr double SearchEnd = 0.8;

int SearchProgress(sphnb_phase phase, double fraction, void* user)
{
  vtkSPHNeighbors* self = static_cast<vtkSPHNeighbors*>(user);
  const double f = (static_cast<double>(phase) + fraction) / SPHNB_PHASE_COUNT_OF;
  self->UpdateProgress(SearchBegin + (SearchEnd - SearchBegin) * f);
  return self->CheckAbort() ? 1 : 0;
}
} // namespace

//------------------------------------------------------------------------------
vtkSPHNeighbors::vtkSPHNeighbors()
  : Radius(0.0)
  , SmoothingLengthArray(nullptr)
  , SupportFactor(2.0)
  , NeighborDefinition(DEFINITION_FIXED_RADIUS)
  , StrictInequality(0)
  , PeriodicAxes{ 0, 0, 0 }
  , PeriodicBox{ 0, 0, 0, 0, 0, 0 }
  , Backend(BACKEND_AUTO)
  , NumberOfThreads(0)
  , GenerateLines(1)
  , GenerateVertices(1)
  , SpacingSampleSize(2000)
  , PointSets(POINT_SETS_ALL)
  , SetIdArray(nullptr)
  , ActivePairs(nullptr)
  , MaskArray(nullptr)
  , Controller(nullptr)
  , UsedRadius(0.0)
  , SearchSeconds(0.0)
  , FilterSeconds(0.0)
  , PairCount(0)
  , Internal(new Internals)
{
  this->SetController(vtkMultiProcessController::GetGlobalController());
}

//------------------------------------------------------------------------------
vtkSPHNeighbors::~vtkSPHNeighbors()
{
  this->SetSmoothingLengthArray(nullptr);
  this->SetSetIdArray(nullptr);
  this->SetActivePairs(nullptr);
  this->SetMaskArray(nullptr);
  this->SetController(nullptr);
  delete this->Internal;
}

//------------------------------------------------------------------------------
const char* vtkSPHNeighbors::GetUsedRadiusSource() const
{
  return this->Internal->UsedRadiusSource.c_str();
}

const char* vtkSPHNeighbors::GetUsedBackend() const
{
  return this->Internal->UsedBackend.c_str();
}

vtkSPHNeighbors::IntValues vtkSPHNeighbors::GetUsedSetIds() const
{
  const std::vector<int>& v = this->Internal->UsedSetIds;
  return IntValues(v.data(), v.size());
}

vtkSPHNeighbors::IntValues vtkSPHNeighbors::GetUsedActivePairs() const
{
  const std::vector<int>& v = this->Internal->UsedActivePairs;
  return IntValues(v.data(), v.size());
}

//------------------------------------------------------------------------------
int vtkSPHNeighbors::FillInputPortInformation(int, vtkInformation* info)
{
  info->Set(vtkAlgorithm::INPUT_REQUIRED_DATA_TYPE(), "vtkPointSet");
  info->Append(vtkAlgorithm::INPUT_REQUIRED_DATA_TYPE(), "vtkCompositeDataSet");
  info->Set(vtkAlgorithm::INPUT_IS_REPEATABLE(), 1);
  return 1;
}

//------------------------------------------------------------------------------
int vtkSPHNeighbors::RequestData(
  vtkInformation*, vtkInformationVector** inputVector, vtkInformationVector* outputVector)
{
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  Internals& in = *this->Internal;
  this->UsedRadius = 0.0;
  in.UsedRadiusSource.clear();
  in.UsedBackend.clear();
  this->SearchSeconds = 0.0;
  this->FilterSeconds = 0.0;
  this->PairCount = 0;
  in.UsedSetIds.clear();
  in.UsedActivePairs.clear();

  vtkDataObject* input = vtkDataObject::GetData(inputVector[0], 0);
  vtkPolyData* output = vtkPolyData::GetData(outputVector, 0);
  if (!input || !output)
  {
    vtkErrorMacro(<< "missing input or output");
    return 0;
  }
  output->Initialize();
  this->UpdateProgress(0.0);

  // In parallel (more than one piece requested from a controller with more
  // than one process) the ranks exchange halo particles: vtkSPHNeighborsHalo.
  // Every failure until the search is done votes no (fail), every rank
  // checks the vote (agreed), so that all ranks stop together.
  vtkInformation* outInfo = outputVector->GetInformationObject(0);
  const int pieces =
    outInfo && outInfo->Has(vtkStreamingDemandDrivenPipeline::UPDATE_NUMBER_OF_PIECES())
    ? outInfo->Get(vtkStreamingDemandDrivenPipeline::UPDATE_NUMBER_OF_PIECES())
    : 1;
  std::unique_ptr<vtkSPHNeighborsHalo> halo(
    pieces > 1 ? vtkSPHNeighborsHalo::For(this->Controller) : nullptr);
  bool voting = halo != nullptr;
  auto fail = [&](int rc) {
    if (voting)
    {
      halo->Agree(false);
    }
    output->Initialize();
    return rc;
  };
  auto agreed = [&]() {
    if (!voting || halo->Agree(true))
    {
      return true;
    }
    vtkErrorMacro(<< "SPH Neighbors failed on another rank (see its message): no output");
    output->Initialize();
    return false;
  };

  // 1. Gather the points of every input connection.
  vtkSPHNeighborsInput gathered;
  {
    std::string error;
    if (!gathered.Gather(inputVector[0], error))
    {
      vtkErrorMacro(<< error);
      return fail(0);
    }
  }
  vtkSmartPointer<vtkPoints> points = gathered.Points;
  vtkSmartPointer<vtkDataSetAttributes> pointData = gathered.PointData;
  if (input->GetFieldData())
  {
    output->GetFieldData()->PassData(input->GetFieldData());
  }
  const vtkIdType n = points ? points->GetNumberOfPoints() : 0;
  if (n > 0 && pieces > 1 && !halo)
  {
    vtkWarningMacro(<< "piece "
                    << outInfo->Get(vtkStreamingDemandDrivenPipeline::UPDATE_PIECE_NUMBER())
                    << " of "
                    << outInfo->Get(vtkStreamingDemandDrivenPipeline::UPDATE_NUMBER_OF_PIECES())
                    << " holds " << n << " particles and is searched on its own (no "
                    << "multi-process controller to exchange halos through): if other pieces "
                    << "hold particles too, pairs across pieces are missed");
  }
  if (!points)
  {
    points = vtkSmartPointer<vtkPoints>::New();
  }
  output->SetPoints(points);
  if (pointData)
  {
    output->GetPointData()->PassData(pointData);
  }
  if (static_cast<size_t>(n) > SPHNB_MAX_POINTS || n > std::numeric_limits<vtkIdType>::max() / 2)
  {
    vtkErrorMacro(<< n << " points: more than sphnb can index (" << SPHNB_MAX_POINTS << ")");
    return fail(0);
  }
  if (halo && vtkSPHNeighborsHalo::HasGhostPoints(pointData))
  {
    vtkErrorMacro(<< "the input has ghost points (vtkGhostType DUPLICATEPOINT, e.g. the output "
                  << "of SPH Neighbors): another rank owns them and they would be searched "
                  << "twice; remove them first (Remove Ghost Information)");
    return fail(0);
  }
  if (!agreed())
  {
    return 0;
  }
  // In parallel: the own point data with GlobalIds (the input's or made).
  vtkNew<vtkPointData> ownData;
  if (halo)
  {
    if (pointData)
    {
      ownData->ShallowCopy(pointData);
    }
    bool generated = false;
    vtkSmartPointer<vtkDataArray> ids = halo->GlobalIds(pointData, n, generated);
    if (generated)
    {
      ownData->SetGlobalIds(ids);
    }
    pointData = ownData.GetPointer();
  }
  const Clock::time_point tGathered = Clock::now();
  sphnb_positions pos = gathered.Positions(points);

  // 2. The radius: one for all, or per particle (the largest R is the reach).
  double radius = this->Radius;
  std::string source = "Radius property";
  const bool perParticle = this->NeighborDefinition != DEFINITION_FIXED_RADIUS;
  if (perParticle)
  {
    vtkDataArray* h = nullptr;
    if (!vtkSPHNeighborsRadius::KernelArray(this, pointData, n, h))
    {
      return fail(0);
    }
    if (!agreed())
    {
      return 0;
    }
    vtkSPHNeighborsRadius::LargestKernel(this, h, halo.get(), radius, source);
  }
  else if (!(radius > 0.0))
  {
    if ((halo ? halo->Sum(n) : n) == 0)
    {
      radius = 1.0;
      source = "1 (no points)";
    }
    else if (!vtkSPHNeighborsRadius::Choose(
               this, pos, points, pointData, halo.get(), radius, source))
    {
      return fail(0);
    }
  }

  // 3. Point sets, the activation table and the mask (agreed over the ranks).
  vtkSPHNeighborsSetPlan plan;
  {
    std::string error;
    if (!vtkSPHNeighborsPointSets::Plan(this, gathered.Leaves, pointData, n, plan, error))
    {
      vtkErrorMacro(<< error);
      return fail(0);
    }
    if (!agreed())
    {
      return 0;
    }
    if (halo && !vtkSPHNeighborsPointSets::Agree(*halo, this, plan, error))
    {
      vtkErrorMacro(<< error); // the same on every rank
      return fail(0);
    }
  }

  // A periodic box: the filter's, or the input's bounds (in parallel, of
  // all ranks' points); the halo reaches across its faces too.
  unsigned axes = (this->PeriodicAxes[0] ? static_cast<unsigned>(SPHNB_PERIODIC_X) : 0u) |
    (this->PeriodicAxes[1] ? static_cast<unsigned>(SPHNB_PERIODIC_Y) : 0u) |
    (this->PeriodicAxes[2] ? static_cast<unsigned>(SPHNB_PERIODIC_Z) : 0u);
  if (!halo && n == 0)
  {
    axes = 0; // nothing to wrap (and no bounds to take)
  }
  double box[6];
  std::copy(this->PeriodicBox, this->PeriodicBox + 6, box);
  if (axes && std::all_of(box, box + 6, [](double v) { return v == 0.0; }))
  {
    double local[6] = { 1, -1, 1, -1, 1, -1 };
    if (points && n > 0)
    {
      points->GetBounds(local);
    }
    std::copy(local, local + 6, box);
    for (int a = 0; halo && a < 3; ++a) // the same calls on every rank
    {
      box[2 * a] = halo->Min(n > 0 ? local[2 * a] : std::numeric_limits<double>::infinity());
      box[2 * a + 1] =
        halo->Max(n > 0 ? local[2 * a + 1] : -std::numeric_limits<double>::infinity());
    }
  }

  // 4. In parallel: the halo, with each particle's set and mask as bytes.
  double haloSeconds = 0.0;
  if (halo)
  {
    vtkNew<vtkUnsignedCharArray> setBytes, maskBytes;
    setBytes->SetName("vtkSPHNeighborsSet");
    maskBytes->SetName("vtkSPHNeighborsMask");
    setBytes->SetNumberOfValues(n);
    maskBytes->SetNumberOfValues(n);
    const unsigned char active = SPHNB_MASK_QUERY | SPHNB_MASK_CANDIDATE;
    for (vtkIdType i = 0; i < n; ++i)
    {
      const size_t k = static_cast<size_t>(i);
      setBytes->SetValue(i, plan.Of.empty() ? 0 : static_cast<unsigned char>(plan.Of[k]));
      maskBytes->SetValue(i, plan.Mask.empty() ? active : plan.Mask[k]);
    }
    ownData->AddArray(setBytes);
    ownData->AddArray(maskBytes);
    const Clock::time_point tHalo = Clock::now();
    halo->Exchange(points, ownData, radius, axes, box);
    haloSeconds = std::chrono::duration<double>(Clock::now() - tHalo).count();
    pos = gathered.Positions(halo->Points());
    const vtkIdType all = halo->Points()->GetNumberOfPoints();
    vtkUnsignedCharArray* sets =
      vtkUnsignedCharArray::SafeDownCast(halo->PointData()->GetArray("vtkSPHNeighborsSet"));
    vtkUnsignedCharArray* masks =
      vtkUnsignedCharArray::SafeDownCast(halo->PointData()->GetArray("vtkSPHNeighborsMask"));
    if (!plan.Of.empty())
    {
      plan.Of.assign(sets->GetPointer(0), sets->GetPointer(0) + all);
    }
    if (!plan.Mask.empty())
    {
      plan.Mask.assign(masks->GetPointer(0), masks->GetPointer(0) + all);
    }
  }
  const size_t S = plan.Ids.size();
  // Every combination and no mask: one plain search (any backend) gives the
  // same answer as the sets would. Otherwise the library searches the
  // particles labelled by set, in the output's order, and gives the results
  // in that order.
  const bool plain =
    n == 0 || (vtkSPHNeighborsPointSets::EveryCombination(plan) && plan.Mask.empty());
  std::vector<uint8_t> setOf;
  if (!plain && S > 1)
  {
    setOf.assign(plan.Of.begin(), plan.Of.end());
  }

  const Clock::time_point tRadius = Clock::now();
  // 5. The search.
  if (!in.Context || in.ContextBackend != this->Backend || in.ContextThreads != this->NumberOfThreads)
  {
    sphnb_destroy(in.Context);
    in.Context = nullptr;
    sphnb_config cfg;
    sphnb_config_init(&cfg);
    cfg.backend = static_cast<sphnb_backend>(this->Backend);
    cfg.threads = this->NumberOfThreads;
    cfg.progress = &SearchProgress;
    cfg.progress_user = this;
    const sphnb_status st = sphnb_create(&cfg, &in.Context);
    if (st != SPHNB_OK)
    {
      vtkErrorMacro(<< "sphnb cannot use backend "
                    << sphnb_backend_name(static_cast<sphnb_backend>(this->Backend)) << " ("
                    << sphnb_status_string(st) << "): " << sphnb_create_error()
                    << "; choose Backend CPU or Auto");
      in.Context = nullptr;
      return fail(0);
    }
    in.ContextBackend = this->Backend;
    in.ContextThreads = this->NumberOfThreads;
  }
  if (sphnb_set_periodic_box(in.Context, axes ? box : nullptr, axes) != SPHNB_OK)
  {
    vtkErrorMacro(<< "PeriodicBox: " << sphnb_last_error(in.Context));
    return fail(0);
  }
  // Lines need no particular order: the search skips sorting them. With
  // per-particle radii they come with the directions each pair holds, in a
  // periodic box with the image of each pair.
  const unsigned what = static_cast<unsigned>(SPHNB_COUNTS) |
    (this->GenerateLines ? static_cast<unsigned>(SPHNB_PAIRS) : 0u) |
    (this->GenerateLines && perParticle ? static_cast<unsigned>(SPHNB_PAIR_FLAGS) : 0u) |
    (this->GenerateLines && axes ? static_cast<unsigned>(SPHNB_PAIR_IMAGES) : 0u);
  sphnb_set_strict(in.Context, this->StrictInequality ? 1 : 0);
  std::vector<double> smoothing;
  if (perParticle)
  {
    vtkSPHNeighborsRadius::SmoothingLengths(
      this, halo ? halo->PointData() : pointData.Get(), pos.count, smoothing);
  }
  const double searchRadius = perParticle && !smoothing.empty() ? 0.0 : radius;
  // The context reads `smoothing` during this search only: every search sets
  // it or turns it off first (so a later one never reads a freed vector).
  sphnb_set_smoothing_lengths(in.Context, nullptr, SPHNB_FLOAT64, 0, 1.0, SPHNB_DEFINITION_FIXED);
  if (perParticle && !smoothing.empty() &&
    sphnb_set_smoothing_lengths(in.Context, smoothing.data(), SPHNB_FLOAT64, 0,
      this->SupportFactor, static_cast<sphnb_definition>(this->NeighborDefinition)) != SPHNB_OK)
  {
    vtkErrorMacro(<< sphnb_last_error(in.Context));
    output->Initialize();
    return 0;
  }
  const sphnb_result* res = nullptr;
  const sphnb_status st = plain
    ? sphnb_search(in.Context, &pos, searchRadius, what, &res)
    : sphnb_search_labelled(in.Context, &pos, setOf.empty() ? nullptr : setOf.data(),
        static_cast<int>(S), plan.Active.data(), plan.Mask.empty() ? nullptr : plan.Mask.data(),
        searchRadius, what, &res);
  if (st == SPHNB_ERR_ABORTED)
  {
    sphnb_reset(in.Context);
    return fail(1);
  }
  if (st != SPHNB_OK)
  {
    std::ostringstream hint;
    if (st == SPHNB_ERR_OUTPUT_TOO_LARGE)
    {
      hint << "; turn GenerateLines off to compute NeighborCount alone, or lower Radius";
    }
    else if (st == SPHNB_ERR_INVALID_RADIUS)
    {
      hint << "; set Radius > 0";
    }
    else if (st == SPHNB_ERR_BACKEND_UNAVAILABLE || st == SPHNB_ERR_BACKEND_FAILURE)
    {
      hint << (plain ? "; choose Backend CPU"
                     : "; inactive set combinations and masks are searched on the CPU only: "
                       "choose Backend CPU or Auto");
    }
    vtkErrorMacro(<< "neighbour search failed (" << sphnb_status_string(st)
                  << "): " << sphnb_last_error(in.Context)
                  << (st == SPHNB_ERR_NONFINITE_POSITION ? std::string()
                                                          : " [radius " + std::to_string(radius) +
                         " from " + source + "]")
                  << hint.str());
    sphnb_reset(in.Context);
    return fail(0);
  }
  if (!agreed())
  {
    sphnb_reset(in.Context);
    return 0;
  }
  voting = false;
  this->UpdateProgress(SearchEnd);
  const Clock::time_point tSearched = Clock::now();

  // 6. The output.
  vtkIdType drawn = static_cast<vtkIdType>(res->pair_count); // lines not flagged ghost
  vtkSPHNeighborsOutput::Stamps stamps;
  const bool built = halo
    ? vtkSPHNeighborsOutput::BuildParallel(this, *halo, res, n, this->GenerateVertices != 0,
        this->GenerateLines != 0, plan.Of, output, drawn, stamps)
    : vtkSPHNeighborsOutput::Build(this, in.Context, res, n, this->GenerateVertices != 0,
        this->GenerateLines != 0, this->NumberOfThreads, output, stamps);
  if (!built)
  {
    sphnb_reset(in.Context); // aborted
    output->Initialize();
    return 1;
  }
  if (res->pair_images)
  {
    // in parallel, the images of the lines BuildParallel drew
    const std::vector<uint8_t> lineImages = halo
      ? vtkSPHNeighborsOutput::DrawnLineBytes(res, res->pair_images, n)
      : std::vector<uint8_t>();
    vtkSPHNeighborsOutput::AddImages(
      output, halo ? lineImages.data() : res->pair_images, box, axes);
  }
  const Clock::time_point tLines = Clock::now();

  // 7. What was used, as members and field data.
  this->UsedRadius = radius;
  in.UsedRadiusSource = source;
  in.UsedBackend = sphnb_backend_name(res->backend);
  this->SearchSeconds = res->seconds;
  this->PairCount = drawn;
  vtkSPHNeighborsOutput::Figures figures;
  figures.Radius = radius;
  figures.RadiusSource = source;
  figures.Backend = in.UsedBackend;
  figures.BackendReason = res->backend_reason ? res->backend_reason : "";
  figures.SearchSeconds = this->SearchSeconds;
  figures.Drawn = drawn;
  sphnb_reset(in.Context);
  res = nullptr;
  const Clock::time_point end = Clock::now();
  this->FilterSeconds = std::chrono::duration<double>(end - start).count();
  figures.FilterSeconds = this->FilterSeconds;
  const Clock::time_point phases[] = { start, tGathered, tRadius, tSearched, stamps.Counts,
    stamps.Vertices, tLines, end };
  std::copy(phases, phases + 8, figures.Phases);
  vtkSPHNeighborsOutput::AddFigures(output->GetFieldData(), figures);
  if (halo)
  {
    vtkSPHNeighborsOutput::AddHaloFigures(output->GetFieldData(), *halo, haloSeconds, n, drawn);
  }
  in.UsedSetIds = plan.Ids;
  in.UsedActivePairs = vtkSPHNeighborsPointSets::ActivePairs(plan);
  // In parallel every rank has the same list: rank 0 reports it.
  vtkSPHNeighborsPointSets::Report(this, plan, output, !halo || halo->Rank() == 0);
  this->UpdateProgress(1.0);
  return 1;
}

//------------------------------------------------------------------------------
void vtkSPHNeighbors::PrintSelf(ostream& os, vtkIndent indent)
{
  this->Superclass::PrintSelf(os, indent);
  os << indent << "Radius: " << this->Radius << "\n";
  os << indent << "SmoothingLengthArray: "
     << (this->SmoothingLengthArray ? this->SmoothingLengthArray : "(none)") << "\n";
  os << indent << "SupportFactor: " << this->SupportFactor << "\n";
  static const char* const definitions[] = { "Fixed radius", "Gather", "Scatter", "Symmetric",
    "Mean" };
  os << indent << "NeighborDefinition: " << definitions[this->NeighborDefinition] << "\n";
  os << indent << "StrictInequality: " << (this->StrictInequality ? "On" : "Off") << "\n";
  os << indent << "PeriodicAxes: " << this->PeriodicAxes[0] << " " << this->PeriodicAxes[1] << " "
     << this->PeriodicAxes[2] << "\n";
  os << indent << "PeriodicBox:";
  for (double v : this->PeriodicBox)
  {
    os << " " << v;
  }
  os << (std::all_of(this->PeriodicBox, this->PeriodicBox + 6, [](double v) { return v == 0.0; })
            ? " (the input's bounds)\n"
            : "\n");
  os << indent << "Backend: "
     << sphnb_backend_name(static_cast<sphnb_backend>(this->Backend)) << "\n";
  os << indent << "NumberOfThreads: " << this->NumberOfThreads << "\n";
  os << indent << "GenerateLines: " << (this->GenerateLines ? "On" : "Off") << "\n";
  os << indent << "GenerateVertices: " << (this->GenerateVertices ? "On" : "Off") << "\n";
  os << indent << "SpacingSampleSize: " << this->SpacingSampleSize << "\n";
  const char* const pointSetNames[] = { "All as one set", "One set per block", "Set id array" };
  os << indent << "PointSets: " << pointSetNames[this->PointSets] << "\n";
  os << indent << "SetIdArray: " << (this->SetIdArray ? this->SetIdArray : "(auto)") << "\n";
  os << indent << "ActivePairs: " << (this->ActivePairs ? this->ActivePairs : "(auto)") << "\n";
  os << indent << "MaskArray: " << (this->MaskArray ? this->MaskArray : "(none)") << "\n";
  os << indent << "Controller: " << static_cast<void*>(this->Controller);
  if (this->Controller)
  {
    os << " (" << this->Controller->GetNumberOfProcesses() << " processes)";
  }
  os << "\n";
  const Internals& in = *this->Internal;
  os << indent << "UsedRadius: " << this->UsedRadius << "\n";
  os << indent << "UsedRadiusSource: " << in.UsedRadiusSource << "\n";
  os << indent << "UsedBackend: " << in.UsedBackend << "\n";
  os << indent << "SearchSeconds: " << this->SearchSeconds << "\n";
  os << indent << "FilterSeconds: " << this->FilterSeconds << "\n";
  os << indent << "PairCount: " << this->PairCount << "\n";
  os << indent << "UsedSetIds:";
  for (int id : in.UsedSetIds)
  {
    os << " " << id;
  }
  os << "\n" << indent << "UsedActivePairs:";
  for (size_t k = 0; k + 1 < in.UsedActivePairs.size(); k += 2)
  {
    os << " " << in.UsedActivePairs[k] << "->" << in.UsedActivePairs[k + 1];
  }
  os << "\n";
  os << indent << "Context: "
     << (in.Context ? std::string("created, backend ") +
           sphnb_backend_name(static_cast<sphnb_backend>(in.ContextBackend)) + ", " +
           std::to_string(in.ContextThreads) + " threads"
                    : std::string("none"))
     << "\n";
}
