/*
 * vtkSPHNeighbors: the VTK face of the sphnb library.
 *
 * Phases of RequestData (progress fractions in brackets):
 *   1. gather   one point set is used in place (its vtkPoints are shared
 *               with the output and handed to sphnb without a copy when
 *               they are float or double); the leaves of a composite data
 *               set are appended into one vtkPoints / vtkPointData  [0]
 *   2. radius   Radius, else SupportFactor x max(h), else 2 x the median
 *               nearest-neighbour distance of a sample of the points
 *   3. search   sphnb_search (COUNTS, plus PAIRS when GenerateLines), its
 *               phases reported through the library's progress callback,
 *               which also carries the abort request back     [0.02 - 0.8]
 *   4. output   NeighborCount, vertex cells, line cells: the offset and
 *               connectivity arrays are filled directly in chunks (abort is
 *               checked between chunks) and handed to vtkCellArray::SetData
 *                                                              [0.8 - 1]
 * The sphnb context is kept between executions (so a GLSL context is set
 * up once) and its result memory is released after every execution.
 */
#include "vtkSPHNeighbors.h"

#include "vtkAOSDataArrayTemplate.h"
#include "vtkCellArray.h"
#include "vtkCompositeDataIterator.h"
#include "vtkCompositeDataSet.h"
#include "vtkDataSetAttributes.h"
#include "vtkDoubleArray.h"
#include "vtkFieldData.h"
#include "vtkIdList.h"
#include "vtkIdTypeArray.h"
#include "vtkInformation.h"
#include "vtkInformationVector.h"
#include "vtkIntArray.h"
#include "vtkMath.h"
#include "vtkNew.h"
#include "vtkObjectFactory.h"
#include "vtkPointData.h"
#include "vtkPointSet.h"
#include "vtkPoints.h"
#include "vtkPolyData.h"
#include "vtkSMPTools.h"
#include "vtkSmartPointer.h"
#include "vtkStaticPointLocator.h"
#include "vtkStringArray.h"
#include "vtkTypeInt32Array.h"
#include "vtkTypeInt64Array.h"

#include "sphnb/sphnb.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <vector>

vtkStandardNewMacro(vtkSPHNeighbors);

struct vtkSPHNeighbors::Internals
{
  sphnb_context* Context = nullptr;
  int ContextBackend = -1;
  int ContextThreads = -1;
  ~Internals() { sphnb_destroy(this->Context); }
};

namespace
{
// Progress of the search maps onto [SearchBegin, SearchEnd] of the filter's.
constexpr double SearchBegin = 0.02;
constexpr double SearchEnd = 0.8;
// Items written between two abort checks / progress updates.
constexpr vtkIdType Chunk = vtkIdType(1) << 20;

// Names SPH codes give their smoothing-length array, in order of preference.
const char* const SmoothingLengthNames[] = { "h", "H", "hsml", "Hsml", "HSML", "FLUID_h",
  "SmoothingLength", "smoothing_length", "smoothingLength", "SmoothingLengths",
  "smoothing_lengths", "smoothinglength" };

int SearchProgress(sphnb_phase phase, double fraction, void* user)
{
  vtkSPHNeighbors* self = static_cast<vtkSPHNeighbors*>(user);
  const double f = (static_cast<double>(phase) + fraction) / SPHNB_PHASE_COUNT_OF;
  self->UpdateProgress(SearchBegin + (SearchEnd - SearchBegin) * f);
  return self->CheckAbort() ? 1 : 0;
}

std::string Lower(const char* s)
{
  std::string r(s ? s : "");
  for (char& c : r)
  {
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  return r;
}

bool IsAutoName(const char* s)
{
  if (!s || !*s)
  {
    return true;
  }
  const std::string l = Lower(s);
  return l == "none" || l == "auto" || l == "(auto)";
}

void AddDouble(vtkFieldData* fd, const char* name, double value)
{
  vtkNew<vtkDoubleArray> a;
  a->SetName(name);
  a->SetNumberOfTuples(1);
  a->SetValue(0, value);
  fd->AddArray(a);
}

void AddString(vtkFieldData* fd, const char* name, const std::string& value)
{
  vtkNew<vtkStringArray> a;
  a->SetName(name);
  a->SetNumberOfTuples(1);
  a->SetValue(0, value);
  fd->AddArray(a);
}

// Writes count per point into a new array of ValueT (int or vtkIdType).
template <typename ArrayT>
vtkSmartPointer<vtkDataArray> MakeCounts(const uint32_t* counts, vtkIdType n)
{
  auto a = vtkSmartPointer<ArrayT>::New();
  a->SetName("NeighborCount");
  a->SetNumberOfValues(n);
  auto* out = a->GetPointer(0);
  using ValueT = typename ArrayT::ValueType;
  vtkSMPTools::For(0, n, [&](vtkIdType b, vtkIdType e) {
    for (vtkIdType i = b; i < e; ++i)
    {
      out[i] = static_cast<ValueT>(counts[i]);
    }
  });
  return a;
}

// One vertex cell per point.
template <typename ArrayT>
void FillVertices(vtkIdType n, vtkCellArray* cells)
{
  using ValueT = typename ArrayT::ValueType;
  vtkNew<ArrayT> offsets;
  vtkNew<ArrayT> conn;
  offsets->SetNumberOfValues(n + 1);
  conn->SetNumberOfValues(n);
  ValueT* o = offsets->GetPointer(0);
  ValueT* c = conn->GetPointer(0);
  vtkSMPTools::For(0, n, [&](vtkIdType b, vtkIdType e) {
    for (vtkIdType i = b; i < e; ++i)
    {
      o[i] = static_cast<ValueT>(i);
      c[i] = static_cast<ValueT>(i);
    }
  });
  o[n] = static_cast<ValueT>(n);
  cells->SetData(offsets, conn);
}

// One line cell per pair; returns false when aborted.
template <typename ArrayT>
bool FillLines(vtkSPHNeighbors* self, const uint32_t* pairs, vtkIdType npairs, vtkCellArray* cells)
{
  using ValueT = typename ArrayT::ValueType;
  vtkNew<ArrayT> offsets;
  vtkNew<ArrayT> conn;
  offsets->SetNumberOfValues(npairs + 1);
  conn->SetNumberOfValues(2 * npairs);
  ValueT* o = offsets->GetPointer(0);
  ValueT* c = conn->GetPointer(0);
  for (vtkIdType first = 0; first < npairs; first += Chunk)
  {
    const vtkIdType last = std::min(first + Chunk, npairs);
    vtkSMPTools::For(first, last, [&](vtkIdType b, vtkIdType e) {
      for (vtkIdType k = b; k < e; ++k)
      {
        o[k] = static_cast<ValueT>(2 * k);
        c[2 * k] = static_cast<ValueT>(pairs[2 * k]);
        c[2 * k + 1] = static_cast<ValueT>(pairs[2 * k + 1]);
      }
    });
    if (self->CheckAbort())
    {
      return false;
    }
    self->UpdateProgress(SearchEnd + (1.0 - SearchEnd) * 0.95 * last / npairs);
  }
  o[npairs] = static_cast<ValueT>(2 * npairs);
  cells->SetData(offsets, conn);
  return true;
}

// Appends the points and the common point arrays of all point-set leaves.
// Returns false (after an error message) for a leaf that is not a point set.
bool GatherComposite(vtkSPHNeighbors* self, vtkCompositeDataSet* cds,
  vtkSmartPointer<vtkPoints>& points, vtkSmartPointer<vtkDataSetAttributes>& pointData,
  std::string& error)
{
  std::vector<vtkPointSet*> leaves;
  vtkSmartPointer<vtkCompositeDataIterator> it;
  it.TakeReference(cds->NewIterator());
  it->SkipEmptyNodesOn();
  for (it->InitTraversal(); !it->IsDoneWithTraversal(); it->GoToNextItem())
  {
    vtkDataObject* obj = it->GetCurrentDataObject();
    vtkPointSet* ps = vtkPointSet::SafeDownCast(obj);
    if (!ps)
    {
      vtkDataSet* ds = vtkDataSet::SafeDownCast(obj);
      if (ds && ds->GetNumberOfPoints() == 0)
      {
        continue;
      }
      error = std::string("block ") + std::to_string(it->GetCurrentFlatIndex()) + " is a " +
        obj->GetClassName() +
        ", not a point set: SPH Neighbors needs particles (vtkPolyData, vtkUnstructuredGrid, "
        "...); convert tables with Table To Points";
      return false;
    }
    if (ps->GetNumberOfPoints() > 0)
    {
      leaves.push_back(ps);
    }
  }
  (void)self;
  if (leaves.empty())
  {
    return true;
  }
  if (leaves.size() == 1)
  {
    points = leaves[0]->GetPoints();
    pointData = leaves[0]->GetPointData();
    return true;
  }
  vtkIdType total = 0;
  int type = VTK_FLOAT;
  for (vtkPointSet* ps : leaves)
  {
    total += ps->GetNumberOfPoints();
    if (ps->GetPoints()->GetDataType() != VTK_FLOAT)
    {
      type = VTK_DOUBLE;
    }
  }
  points = vtkSmartPointer<vtkPoints>::New();
  points->SetDataType(type);
  points->SetNumberOfPoints(total);
  vtkDataSetAttributes::FieldList fields(static_cast<int>(leaves.size()));
  for (vtkPointSet* ps : leaves)
  {
    fields.IntersectFieldList(ps->GetPointData());
  }
  vtkSmartPointer<vtkPointData> pd = vtkSmartPointer<vtkPointData>::New();
  pd->CopyAllocate(fields, total);
  vtkIdType offset = 0;
  for (size_t i = 0; i < leaves.size(); ++i)
  {
    const vtkIdType m = leaves[i]->GetNumberOfPoints();
    points->GetData()->InsertTuples(offset, m, 0, leaves[i]->GetPoints()->GetData());
    pd->CopyData(fields, leaves[i]->GetPointData(), static_cast<int>(i), offset, m, 0);
    offset += m;
  }
  pointData = pd;
  return true;
}
} // namespace

//------------------------------------------------------------------------------
vtkSPHNeighbors::vtkSPHNeighbors()
  : Radius(0.0)
  , SmoothingLengthArray(nullptr)
  , SupportFactor(2.0)
  , Backend(BACKEND_AUTO)
  , NumberOfThreads(0)
  , GenerateLines(1)
  , GenerateVertices(1)
  , SpacingSampleSize(2000)
  , UsedRadius(0.0)
  , SearchSeconds(0.0)
  , FilterSeconds(0.0)
  , PairCount(0)
  , Internal(new Internals)
{
}

//------------------------------------------------------------------------------
vtkSPHNeighbors::~vtkSPHNeighbors()
{
  this->SetSmoothingLengthArray(nullptr);
  delete this->Internal;
}

//------------------------------------------------------------------------------
int vtkSPHNeighbors::FillInputPortInformation(int, vtkInformation* info)
{
  info->Set(vtkAlgorithm::INPUT_REQUIRED_DATA_TYPE(), "vtkPointSet");
  info->Append(vtkAlgorithm::INPUT_REQUIRED_DATA_TYPE(), "vtkCompositeDataSet");
  return 1;
}

//------------------------------------------------------------------------------
bool vtkSPHNeighbors::ChooseRadius(
  vtkPoints* points, vtkDataSetAttributes* pointData, double& radius, std::string& source)
{
  // 1. A smoothing-length array: the named one, else the usual names.
  vtkDataArray* h = nullptr;
  if (!IsAutoName(this->SmoothingLengthArray))
  {
    h = pointData ? pointData->GetArray(this->SmoothingLengthArray) : nullptr;
    if (!h)
    {
      vtkWarningMacro(<< "SmoothingLengthArray '" << this->SmoothingLengthArray
                      << "' is not a point array of the input; looking for h, hsml, ...");
    }
    else if (h->GetNumberOfComponents() != 1)
    {
      vtkWarningMacro(<< "SmoothingLengthArray '" << this->SmoothingLengthArray << "' has "
                      << h->GetNumberOfComponents() << " components, not 1: ignored");
      h = nullptr;
    }
  }
  if (!h && pointData)
  {
    for (const char* name : SmoothingLengthNames)
    {
      vtkDataArray* a = pointData->GetArray(name);
      if (a && a->GetNumberOfComponents() == 1)
      {
        h = a;
        break;
      }
    }
  }
  if (!h && pointData)
  {
    // The same names in any letter case (e.g. "HSML", "Smoothing_Length").
    for (int i = 0; i < pointData->GetNumberOfArrays() && !h; ++i)
    {
      vtkDataArray* a = pointData->GetArray(i);
      if (!a || !a->GetName() || a->GetNumberOfComponents() != 1)
      {
        continue;
      }
      const std::string l = Lower(a->GetName());
      for (const char* name : SmoothingLengthNames)
      {
        if (l == Lower(name))
        {
          h = a;
          break;
        }
      }
    }
  }
  if (h)
  {
    double range[2] = { 0.0, 0.0 };
    h->GetFiniteRange(range, 0);
    if (std::isfinite(range[1]) && range[1] > 0.0)
    {
      radius = this->SupportFactor * range[1];
      std::ostringstream s;
      s << "SupportFactor " << this->SupportFactor << " x max(" << h->GetName()
        << ") = " << this->SupportFactor << " x " << range[1];
      if (range[0] < range[1])
      {
        s << " (h varies from " << range[0] << "; the largest is used)";
      }
      source = s.str();
      vtkWarningMacro(<< "Radius 0: chose radius " << radius << " = " << source);
      return true;
    }
    vtkWarningMacro(<< "smoothing-length array '" << h->GetName()
                    << "' has no positive finite value; estimating the particle spacing");
  }

  // 2. Twice the typical particle spacing.
  const vtkIdType n = points->GetNumberOfPoints();
  // The locator below must not see NaN or infinity; the library's own check
  // reports such a position, so hand it any radius and let it fail.
  vtkDataArray* coords = points->GetData();
  bool finite = true;
  for (vtkIdType i = 0; i < n && finite; ++i)
  {
    const double* x = coords->GetTuple3(i);
    finite = std::isfinite(x[0]) && std::isfinite(x[1]) && std::isfinite(x[2]);
  }
  if (!finite)
  {
    radius = 1.0;
    source = "none (positions not finite)";
    return true;
  }
  if (n < 2)
  {
    radius = 1.0;
    source = "1 (fewer than 2 points: no spacing to measure)";
    vtkWarningMacro(<< "Radius 0: chose radius 1 (fewer than 2 points)");
    return true;
  }
  vtkNew<vtkPolyData> cloud;
  cloud->SetPoints(points);
  vtkNew<vtkStaticPointLocator> locator;
  locator->SetDataSet(cloud);
  locator->BuildLocator();
  const vtkIdType samples = std::min<vtkIdType>(n, this->SpacingSampleSize);
  std::vector<double> nn(static_cast<size_t>(samples), 0.0);
  vtkSMPTools::For(0, samples, [&](vtkIdType b, vtkIdType e) {
    vtkNew<vtkIdList> ids;
    double x[3], y[3];
    for (vtkIdType k = b; k < e; ++k)
    {
      const vtkIdType i = (k * n) / samples;
      points->GetPoint(i, x);
      locator->FindClosestNPoints(2, x, ids);
      double d = 0.0;
      for (vtkIdType m = 0; m < ids->GetNumberOfIds(); ++m)
      {
        if (ids->GetId(m) != i)
        {
          points->GetPoint(ids->GetId(m), y);
          d = std::sqrt(vtkMath::Distance2BetweenPoints(x, y));
          break;
        }
      }
      nn[static_cast<size_t>(k)] = d;
    }
  });
  std::vector<double> positive;
  positive.reserve(nn.size());
  for (double d : nn)
  {
    if (d > 0.0)
    {
      positive.push_back(d);
    }
  }
  if (positive.empty())
  {
    vtkErrorMacro(<< "Radius 0 and every sampled particle coincides with another: "
                  << "no spacing to choose a radius from; set Radius > 0");
    return false;
  }
  const size_t mid = positive.size() / 2;
  std::nth_element(positive.begin(), positive.begin() + mid, positive.end());
  const double spacing = positive[mid];
  radius = 2.0 * spacing;
  std::ostringstream s;
  s << "2 x median nearest-neighbour distance " << spacing << " (" << samples
    << " sampled particles; no smoothing-length array)";
  source = s.str();
  vtkWarningMacro(<< "Radius 0: chose radius " << radius << " = " << source);
  return true;
}

//------------------------------------------------------------------------------
int vtkSPHNeighbors::RequestData(
  vtkInformation*, vtkInformationVector** inputVector, vtkInformationVector* outputVector)
{
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  this->UsedRadius = 0.0;
  this->UsedRadiusSource.clear();
  this->UsedBackend.clear();
  this->SearchSeconds = 0.0;
  this->FilterSeconds = 0.0;
  this->PairCount = 0;

  vtkDataObject* input = vtkDataObject::GetData(inputVector[0], 0);
  vtkPolyData* output = vtkPolyData::GetData(outputVector, 0);
  if (!input || !output)
  {
    vtkErrorMacro(<< "missing input or output");
    return 0;
  }
  output->Initialize();
  this->UpdateProgress(0.0);

  // 1. Gather the points.
  vtkSmartPointer<vtkPoints> points;
  vtkSmartPointer<vtkDataSetAttributes> pointData;
  if (vtkPointSet* ps = vtkPointSet::SafeDownCast(input))
  {
    points = ps->GetPoints();
    pointData = ps->GetPointData();
  }
  else if (vtkCompositeDataSet* cds = vtkCompositeDataSet::SafeDownCast(input))
  {
    std::string error;
    if (!GatherComposite(this, cds, points, pointData, error))
    {
      vtkErrorMacro(<< error);
      return 0;
    }
  }
  else
  {
    vtkErrorMacro(<< "the input is a " << input->GetClassName()
                  << ", not a point set: SPH Neighbors needs particles (vtkPolyData, "
                  << "vtkUnstructuredGrid, ...); convert tables with Table To Points");
    return 0;
  }
  if (input->GetFieldData())
  {
    output->GetFieldData()->PassData(input->GetFieldData());
  }
  const vtkIdType n = points ? points->GetNumberOfPoints() : 0;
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
    output->Initialize();
    return 0;
  }

  // 2. Positions in place when float or double (vtkPoints are packed xyz).
  sphnb_positions pos;
  pos.count = static_cast<size_t>(n);
  pos.stride = 0;
  vtkSmartPointer<vtkDoubleArray> converted;
  vtkDataArray* coords = points->GetData();
  if (auto* f = vtkAOSDataArrayTemplate<float>::FastDownCast(coords))
  {
    pos.data = f->GetPointer(0);
    pos.type = SPHNB_FLOAT32;
  }
  else if (auto* d = vtkAOSDataArrayTemplate<double>::FastDownCast(coords))
  {
    pos.data = d->GetPointer(0);
    pos.type = SPHNB_FLOAT64;
  }
  else
  {
    converted = vtkSmartPointer<vtkDoubleArray>::New();
    converted->SetNumberOfComponents(3);
    converted->SetNumberOfTuples(n);
    for (vtkIdType i = 0; i < n; ++i)
    {
      converted->SetTuple(i, coords->GetTuple3(i));
    }
    pos.data = converted->GetPointer(0);
    pos.type = SPHNB_FLOAT64;
  }

  // 3. The radius.
  double radius = this->Radius;
  std::string source = "Radius property";
  if (!(radius > 0.0))
  {
    if (n == 0)
    {
      radius = 1.0;
      source = "1 (no points)";
    }
    else if (!this->ChooseRadius(points, pointData, radius, source))
    {
      output->Initialize();
      return 0;
    }
  }

  // 4. The search.
  Internals& in = *this->Internal;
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
      output->Initialize();
      return 0;
    }
    in.ContextBackend = this->Backend;
    in.ContextThreads = this->NumberOfThreads;
  }
  const unsigned what =
    static_cast<unsigned>(SPHNB_COUNTS) | (this->GenerateLines ? static_cast<unsigned>(SPHNB_PAIRS) : 0u);
  const sphnb_result* res = nullptr;
  const sphnb_status st = sphnb_search(in.Context, &pos, radius, what, &res);
  if (st == SPHNB_ERR_ABORTED)
  {
    sphnb_reset(in.Context);
    output->Initialize();
    return 1;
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
      hint << "; choose Backend CPU";
    }
    vtkErrorMacro(<< "neighbour search failed (" << sphnb_status_string(st)
                  << "): " << sphnb_last_error(in.Context)
                  << (st == SPHNB_ERR_NONFINITE_POSITION ? std::string()
                                                          : " [radius " + std::to_string(radius) +
                         " from " + source + "]")
                  << hint.str());
    sphnb_reset(in.Context);
    output->Initialize();
    return 0;
  }
  this->UpdateProgress(SearchEnd);

  // 5. The output.
  vtkSmartPointer<vtkDataArray> counts;
  if (res->max_count <= static_cast<uint32_t>(VTK_INT_MAX))
  {
    counts = MakeCounts<vtkIntArray>(res->counts, n);
  }
  else
  {
    counts = MakeCounts<vtkIdTypeArray>(res->counts, n);
  }
  output->GetPointData()->AddArray(counts);
  output->GetPointData()->SetActiveScalars("NeighborCount");

  // 32-bit cell arrays when every offset fits: half the memory and time.
  const vtkIdType npairs = static_cast<vtkIdType>(res->pair_count);
  const bool small = n < VTK_TYPE_INT32_MAX && 2 * npairs < VTK_TYPE_INT32_MAX;
  if (this->GenerateVertices)
  {
    vtkNew<vtkCellArray> verts;
    if (small)
    {
      FillVertices<vtkTypeInt32Array>(n, verts);
    }
    else
    {
      FillVertices<vtkTypeInt64Array>(n, verts);
    }
    output->SetVerts(verts);
  }
  if (this->GenerateLines)
  {
    vtkNew<vtkCellArray> lines;
    const bool done = small ? FillLines<vtkTypeInt32Array>(this, res->pairs, npairs, lines)
                            : FillLines<vtkTypeInt64Array>(this, res->pairs, npairs, lines);
    if (!done)
    {
      sphnb_reset(in.Context);
      output->Initialize();
      return 1;
    }
    output->SetLines(lines);
  }

  this->UsedRadius = radius;
  this->UsedRadiusSource = source;
  this->UsedBackend = sphnb_backend_name(res->backend);
  this->SearchSeconds = res->seconds;
  this->PairCount = npairs;
  const std::string reason = res->backend_reason ? res->backend_reason : "";
  sphnb_reset(in.Context);
  this->FilterSeconds = std::chrono::duration<double>(Clock::now() - start).count();

  vtkFieldData* fd = output->GetFieldData();
  AddDouble(fd, "SPHNeighborsRadius", radius);
  AddString(fd, "SPHNeighborsRadiusSource", source);
  AddString(fd, "SPHNeighborsBackend", this->UsedBackend);
  AddString(fd, "SPHNeighborsBackendReason", reason);
  AddDouble(fd, "SPHNeighborsSearchSeconds", this->SearchSeconds);
  AddDouble(fd, "SPHNeighborsFilterSeconds", this->FilterSeconds);
  vtkNew<vtkIdTypeArray> pc;
  pc->SetName("SPHNeighborsPairCount");
  pc->SetNumberOfTuples(1);
  pc->SetValue(0, npairs);
  fd->AddArray(pc);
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
  os << indent << "Backend: "
     << sphnb_backend_name(static_cast<sphnb_backend>(this->Backend)) << "\n";
  os << indent << "NumberOfThreads: " << this->NumberOfThreads << "\n";
  os << indent << "GenerateLines: " << (this->GenerateLines ? "On" : "Off") << "\n";
  os << indent << "GenerateVertices: " << (this->GenerateVertices ? "On" : "Off") << "\n";
  os << indent << "SpacingSampleSize: " << this->SpacingSampleSize << "\n";
  os << indent << "UsedRadius: " << this->UsedRadius << "\n";
  os << indent << "UsedRadiusSource: " << this->UsedRadiusSource << "\n";
  os << indent << "UsedBackend: " << this->UsedBackend << "\n";
  os << indent << "SearchSeconds: " << this->SearchSeconds << "\n";
  os << indent << "FilterSeconds: " << this->FilterSeconds << "\n";
  os << indent << "PairCount: " << this->PairCount << "\n";
  os << indent << "Context: " << (this->Internal->Context ? "created" : "none") << "\n";
}
