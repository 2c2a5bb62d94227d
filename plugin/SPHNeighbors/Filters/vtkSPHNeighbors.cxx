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
#include "vtkIdTypeArray.h"
#include "vtkInformation.h"
#include "vtkInformationVector.h"
#include "vtkIntArray.h"
#include "vtkNew.h"
#include "vtkObjectFactory.h"
#include "vtkPointData.h"
#include "vtkPointSet.h"
#include "vtkPoints.h"
#include "vtkPolyData.h"
#include "vtkSmartPointer.h"
#include "vtkStreamingDemandDrivenPipeline.h"
#include "vtkStringArray.h"
#include "vtkTypeInt32Array.h"
#include "vtkTypeInt64Array.h"

#include "sphnb/sphnb.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <mutex>
#include <sstream>
#include <system_error>
#include <thread>
#include <unordered_map>
#include <vector>

vtkStandardNewMacro(vtkSPHNeighbors);

// The sphnb context, and the allocator handed to it: malloc / free that also
// remember the live blocks, so that the block holding the pair list can be
// adopted by the output's line connectivity instead of being copied (see
// "Zero copy" in RequestData). sphnb calls both from the calling thread only.
struct vtkSPHNeighbors::Internals
{
  sphnb_context* Context = nullptr;
  int ContextBackend = -1;
  int ContextThreads = -1;
  std::unordered_map<void*, size_t> Live; // block -> size
  void* Adopted = nullptr;                // a block the filter keeps
  bool AdoptedReleased = false;           // sphnb has deallocated it

  static void* Allocate(size_t size, void* user)
  {
    Internals* self = static_cast<Internals*>(user);
    void* block = std::malloc(size ? size : 1);
    if (block)
    {
      try
      {
        self->Live[block] = size;
      }
      catch (...)
      {
        std::free(block);
        return nullptr;
      }
    }
    return block;
  }
  static void Deallocate(void* block, void* user)
  {
    if (!block)
    {
      return;
    }
    Internals* self = static_cast<Internals*>(user);
    self->Live.erase(block);
    if (block == self->Adopted)
    {
      self->AdoptedReleased = true; // now the filter's: freed by VTK
      return;
    }
    std::free(block);
  }
  ~Internals() { sphnb_destroy(this->Context); }
};

namespace
{
// Progress of the search maps onto [SearchBegin, SearchEnd] of the filter's.
constexpr double SearchBegin = 0.02;
constexpr double SearchEnd = 0.8;
// Items written between two abort checks / progress updates.
constexpr vtkIdType Chunk = vtkIdType(1) << 20;

// Pair lists adopted as line connectivity: data pointer -> allocator block.
// The arrays free them through FreeAdoptedBlock, from any thread, possibly
// after the filter is gone.
std::mutex& AdoptedMutex()
{
  static std::mutex m;
  return m;
}
std::unordered_map<void*, void*>& AdoptedBlocks()
{
  static std::unordered_map<void*, void*> blocks;
  return blocks;
}
bool AdoptBlock(void* data, void* block)
{
  std::lock_guard<std::mutex> lock(AdoptedMutex());
  try
  {
    AdoptedBlocks()[data] = block;
  }
  catch (...)
  {
    return false;
  }
  return true;
}
void FreeAdoptedBlock(void* data)
{
  void* block = nullptr;
  {
    std::lock_guard<std::mutex> lock(AdoptedMutex());
    auto it = AdoptedBlocks().find(data);
    if (it != AdoptedBlocks().end())
    {
      block = it->second;
      AdoptedBlocks().erase(it);
    }
  }
  std::free(block);
}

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

// Runs fn(begin, end) over [0, n) in chunks on `threads` threads, the
// calling thread being one of them (0 = one per processor). Only the calling
// thread reports progress (from p0 to p1) and checks abort, once per chunk;
// the others stop at their next chunk. Returns false when aborted. Threads
// of its own rather than vtkSMPTools: Debian's VTK defaults to the
// Sequential SMP backend, and these loops are memory-bound copies.
template <typename Fn>
bool ParallelFor(vtkSPHNeighbors* self, vtkIdType n, int threads, double p0, double p1, Fn fn)
{
  if (threads <= 0)
  {
    threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  }
  const vtkIdType minimum = Chunk / 4; // below this per thread, fewer threads
  threads = static_cast<int>(std::max<vtkIdType>(1, std::min<vtkIdType>(threads, n / minimum)));
  std::atomic<bool> stop(false);
  auto work = [&](int t) {
    const vtkIdType b = n * t / threads;
    const vtkIdType e = n * (t + 1) / threads;
    for (vtkIdType first = b; first < e; first += Chunk)
    {
      if (stop.load(std::memory_order_relaxed))
      {
        return;
      }
      const vtkIdType last = std::min(first + Chunk, e);
      fn(first, last);
      if (t == 0 && self)
      {
        if (self->CheckAbort())
        {
          stop.store(true);
          return;
        }
        self->UpdateProgress(p0 + (p1 - p0) * static_cast<double>(last - b) / (e - b));
      }
    }
  };
  std::vector<std::thread> pool;
  int spawned = 1;
  try
  {
    for (; spawned < threads; ++spawned)
    {
      pool.emplace_back(work, spawned);
    }
  }
  catch (const std::system_error&)
  {
    // No more threads: the calling thread does the remaining parts.
  }
  work(0);
  for (int t = spawned; t < threads; ++t)
  {
    work(t);
  }
  for (std::thread& th : pool)
  {
    th.join();
  }
  return !stop.load();
}

// NeighborCount as int (memcpy: the counts fit) or as vtkIdType.
template <typename ArrayT>
vtkSmartPointer<vtkDataArray> MakeCounts(const uint32_t* counts, vtkIdType n, int threads)
{
  using ValueT = typename ArrayT::ValueType;
  auto a = vtkSmartPointer<ArrayT>::New();
  a->SetName("NeighborCount");
  a->SetNumberOfValues(n);
  ValueT* out = a->GetPointer(0);
  ParallelFor(nullptr, n, threads, 0.0, 0.0, [&](vtkIdType b, vtkIdType e) {
    if (sizeof(ValueT) == sizeof(uint32_t))
    {
      std::memcpy(out + b, counts + b, static_cast<size_t>(e - b) * sizeof(uint32_t));
    }
    else
    {
      for (vtkIdType i = b; i < e; ++i)
      {
        out[i] = static_cast<ValueT>(counts[i]);
      }
    }
  });
  return a;
}

// One vertex cell per point.
template <typename ArrayT>
void FillVertices(vtkIdType n, vtkCellArray* cells, int threads)
{
  using ValueT = typename ArrayT::ValueType;
  vtkNew<ArrayT> offsets;
  vtkNew<ArrayT> conn;
  offsets->SetNumberOfValues(n + 1);
  conn->SetNumberOfValues(n);
  ValueT* o = offsets->GetPointer(0);
  ValueT* c = conn->GetPointer(0);
  ParallelFor(nullptr, n, threads, 0.0, 0.0, [&](vtkIdType b, vtkIdType e) {
    for (vtkIdType i = b; i < e; ++i)
    {
      o[i] = static_cast<ValueT>(i);
      c[i] = static_cast<ValueT>(i);
    }
  });
  o[n] = static_cast<ValueT>(n);
  cells->SetData(offsets, conn);
}

// Offsets 0, 2, 4, ... of one line cell per pair; nullptr when aborted.
template <typename ArrayT>
vtkSmartPointer<ArrayT> LineOffsets(vtkSPHNeighbors* self, vtkIdType npairs, int threads)
{
  using ValueT = typename ArrayT::ValueType;
  auto offsets = vtkSmartPointer<ArrayT>::New();
  offsets->SetNumberOfValues(npairs + 1);
  ValueT* o = offsets->GetPointer(0);
  const bool done = ParallelFor(self, npairs + 1, threads, SearchEnd + 0.02, 0.9,
    [&](vtkIdType b, vtkIdType e) {
      for (vtkIdType k = b; k < e; ++k)
      {
        o[k] = static_cast<ValueT>(2 * k);
      }
    });
  return done ? offsets : nullptr;
}

// The connectivity as a copy of the library's pairs (i, j), i < j, which are
// the connectivity itself (a memcpy for 32-bit storage); nullptr when aborted.
template <typename ArrayT>
vtkSmartPointer<ArrayT> LineConnectivity(
  vtkSPHNeighbors* self, const uint32_t* pairs, vtkIdType npairs, int threads)
{
  using ValueT = typename ArrayT::ValueType;
  auto conn = vtkSmartPointer<ArrayT>::New();
  conn->SetNumberOfValues(2 * npairs);
  ValueT* c = conn->GetPointer(0);
  const bool done =
    ParallelFor(self, npairs, threads, 0.9, 0.98, [&](vtkIdType b, vtkIdType e) {
      if (sizeof(ValueT) == sizeof(uint32_t))
      {
        std::memcpy(c + 2 * b, pairs + 2 * b, static_cast<size_t>(e - b) * 2 * sizeof(uint32_t));
      }
      else
      {
        for (vtkIdType k = 2 * b; k < 2 * e; ++k)
        {
          c[k] = static_cast<ValueT>(pairs[k]);
        }
      }
    });
  return done ? conn : nullptr;
}

// Whether every coordinate is finite (NaN and infinity are reported by the
// library's own validation, in its words).
template <typename T>
bool AllFinite(const T* x, vtkIdType n)
{
  for (vtkIdType i = 0; i < 3 * n; ++i)
  {
    if (!std::isfinite(x[i]))
    {
      return false;
    }
  }
  return true;
}

struct CellKey
{
  long long v[3];
  bool operator==(const CellKey& o) const
  {
    return v[0] == o.v[0] && v[1] == o.v[1] && v[2] == o.v[2];
  }
};
struct CellKeyHash
{
  size_t operator()(const CellKey& k) const
  {
    const unsigned long long h = static_cast<unsigned long long>(k.v[0]) * 73856093ull ^
      static_cast<unsigned long long>(k.v[1]) * 19349663ull ^
      static_cast<unsigned long long>(k.v[2]) * 83492791ull;
    return static_cast<size_t>(h ^ (h >> 29));
  }
};

// Median distance from `samples` particles (evenly spread over the index
// range) to their nearest other particle, ignoring coincident ones; 0 when
// every sampled particle coincides with another. One pass over all points
// per attempt: only the cells around the samples are binned, with a cell
// size c from the bounding box; a nearest neighbour found within c is exact,
// the others are "farther than c", and c doubles until more than half of the
// samples are resolved, so the median is exact. Positions must be finite.
template <typename T>
double MedianSpacing(const T* x, vtkIdType n, vtkIdType samples)
{
  double lo[3], hi[3];
  for (int a = 0; a < 3; ++a)
  {
    lo[a] = hi[a] = static_cast<double>(x[a]);
  }
  for (vtkIdType i = 1; i < n; ++i)
  {
    for (int a = 0; a < 3; ++a)
    {
      const double v = static_cast<double>(x[3 * i + a]);
      lo[a] = std::min(lo[a], v);
      hi[a] = std::max(hi[a], v);
    }
  }
  double volume = 1.0, largest = 0.0;
  int dims = 0;
  for (int a = 0; a < 3; ++a)
  {
    const double e = hi[a] - lo[a];
    largest = std::max(largest, e);
    if (e > 0.0)
    {
      volume *= e;
      ++dims;
    }
  }
  if (dims == 0)
  {
    return 0.0;
  }
  // Uniform density would give a spacing of (volume / n)^(1/dims).
  double c = 1.5 * std::pow(volume / static_cast<double>(n), 1.0 / dims);
  c = std::max(c, largest * 1e-12); // cell indices stay far inside long long
  std::vector<vtkIdType> ids(static_cast<size_t>(samples));
  for (vtkIdType k = 0; k < samples; ++k)
  {
    ids[static_cast<size_t>(k)] = (k * n) / samples;
  }
  for (int attempt = 0; attempt < 64; ++attempt, c *= 2.0)
  {
    auto cellOf = [&](const T* p) {
      CellKey key;
      for (int a = 0; a < 3; ++a)
      {
        key.v[a] = static_cast<long long>(std::floor((static_cast<double>(p[a]) - lo[a]) / c));
      }
      return key;
    };
    std::unordered_map<CellKey, size_t, CellKeyHash> cells;
    for (vtkIdType s : ids)
    {
      const CellKey k = cellOf(x + 3 * s);
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx)
          {
            const CellKey m = { { k.v[0] + dx, k.v[1] + dy, k.v[2] + dz } };
            cells.emplace(m, cells.size());
          }
    }
    // A bitmap of the cells' hashes rejects most points without a map look-up.
    const CellKeyHash hash;
    std::vector<uint64_t> bits(size_t(1) << 14); // 2^20 bits
    const size_t mask = (bits.size() * 64) - 1;
    for (const auto& cell : cells)
    {
      const size_t hb = hash(cell.first) & mask;
      bits[hb >> 6] |= uint64_t(1) << (hb & 63);
    }
    std::vector<std::vector<vtkIdType>> members(cells.size());
    for (vtkIdType i = 0; i < n; ++i)
    {
      const CellKey key = cellOf(x + 3 * i);
      const size_t hb = hash(key) & mask;
      if (!(bits[hb >> 6] >> (hb & 63) & 1u))
      {
        continue;
      }
      auto it = cells.find(key);
      if (it != cells.end())
      {
        members[it->second].push_back(i);
      }
    }
    std::vector<double> nn;
    nn.reserve(ids.size());
    size_t resolved = 0;
    for (vtkIdType s : ids)
    {
      const T* p = x + 3 * s;
      const CellKey k = cellOf(p);
      double best = std::numeric_limits<double>::infinity();
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx)
          {
            const CellKey m = { { k.v[0] + dx, k.v[1] + dy, k.v[2] + dz } };
            for (vtkIdType j : members[cells.find(m)->second])
            {
              if (j == s)
              {
                continue;
              }
              const T* q = x + 3 * j;
              const double ddx = static_cast<double>(p[0]) - static_cast<double>(q[0]);
              const double ddy = static_cast<double>(p[1]) - static_cast<double>(q[1]);
              const double ddz = static_cast<double>(p[2]) - static_cast<double>(q[2]);
              const double d2 = ddx * ddx + ddy * ddy + ddz * ddz;
              if (d2 > 0.0)
              {
                best = std::min(best, d2);
              }
            }
          }
      const double d = std::sqrt(best);
      if (d <= c)
      {
        ++resolved;
        nn.push_back(d);
      }
      else
      {
        nn.push_back(std::numeric_limits<double>::infinity());
      }
    }
    // Coincident particles were skipped (d2 > 0): a sample whose only
    // neighbours coincide with it stays unresolved, so when none is resolved
    // after c covers the whole box, every sample coincides with others.
    if (2 * resolved > nn.size())
    {
      const size_t mid = nn.size() / 2;
      std::nth_element(nn.begin(), nn.begin() + static_cast<std::ptrdiff_t>(mid), nn.end());
      return nn[mid];
    }
    if (c > 2.0 * largest && resolved == 0)
    {
      return 0.0;
    }
  }
  return 0.0;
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
bool vtkSPHNeighbors::ChooseRadius(const sphnb_positions& pos, vtkDataSetAttributes* pointData,
  double& radius, std::string& source)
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
  const vtkIdType n = static_cast<vtkIdType>(pos.count);
  const bool finite = pos.type == SPHNB_FLOAT32
    ? AllFinite(static_cast<const float*>(pos.data), n)
    : AllFinite(static_cast<const double*>(pos.data), n);
  if (!finite)
  {
    // The library's validation reports the first such position.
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
  const vtkIdType samples = std::min<vtkIdType>(n, this->SpacingSampleSize);
  const double spacing = pos.type == SPHNB_FLOAT32
    ? MedianSpacing(static_cast<const float*>(pos.data), n, samples)
    : MedianSpacing(static_cast<const double*>(pos.data), n, samples);
  if (!(spacing > 0.0) || !std::isfinite(spacing))
  {
    vtkErrorMacro(<< "Radius 0 and every sampled particle coincides with another: "
                  << "no spacing to choose a radius from; set Radius > 0");
    return false;
  }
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
  vtkInformation* outInfo = outputVector->GetInformationObject(0);
  if (n > 0 && outInfo && outInfo->Has(vtkStreamingDemandDrivenPipeline::UPDATE_NUMBER_OF_PIECES()) &&
    outInfo->Get(vtkStreamingDemandDrivenPipeline::UPDATE_NUMBER_OF_PIECES()) > 1)
  {
    vtkWarningMacro(<< "piece "
                    << outInfo->Get(vtkStreamingDemandDrivenPipeline::UPDATE_PIECE_NUMBER())
                    << " of "
                    << outInfo->Get(vtkStreamingDemandDrivenPipeline::UPDATE_NUMBER_OF_PIECES())
                    << " holds " << n << " particles and is searched on its own: if other pieces "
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
    output->Initialize();
    return 0;
  }

  const Clock::time_point tGathered = Clock::now();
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
    else if (!this->ChooseRadius(pos, pointData, radius, source))
    {
      output->Initialize();
      return 0;
    }
  }

  const Clock::time_point tRadius = Clock::now();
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
    cfg.allocator.allocate = &Internals::Allocate;
    cfg.allocator.deallocate = &Internals::Deallocate;
    cfg.allocator.user = &in;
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

  const Clock::time_point tSearched = Clock::now();
  // 5. The output.
  vtkSmartPointer<vtkDataArray> counts;
  if (res->max_count <= static_cast<uint32_t>(VTK_INT_MAX))
  {
    counts = MakeCounts<vtkIntArray>(res->counts, n, this->NumberOfThreads);
  }
  else
  {
    counts = MakeCounts<vtkIdTypeArray>(res->counts, n, this->NumberOfThreads);
  }
  output->GetPointData()->AddArray(counts);
  output->GetPointData()->SetActiveScalars("NeighborCount");

  // 32-bit cell arrays when every offset fits: half the memory and time.
  const vtkIdType npairs = static_cast<vtkIdType>(res->pair_count);
  const bool small = n < VTK_TYPE_INT32_MAX && 2 * npairs < VTK_TYPE_INT32_MAX;
  const Clock::time_point tCounts = Clock::now();
  if (this->GenerateVertices)
  {
    vtkNew<vtkCellArray> verts;
    if (small)
    {
      FillVertices<vtkTypeInt32Array>(n, verts, this->NumberOfThreads);
    }
    else
    {
      FillVertices<vtkTypeInt64Array>(n, verts, this->NumberOfThreads);
    }
    output->SetVerts(verts);
  }
  const Clock::time_point tVertices = Clock::now();
  // Zero copy: with 32-bit storage the pair list (i, j), i < j, is the line
  // connectivity bit for bit. When it is a block of its own (from the
  // allocator above) the connectivity array takes it over once sphnb_reset
  // has let go of it, and frees it with free(); otherwise it is copied.
  vtkSmartPointer<vtkCellArray> lines;
  vtkSmartPointer<vtkDataArray> lineOffsets;
  void* adopt = nullptr;
  if (this->GenerateLines)
  {
    lines = vtkSmartPointer<vtkCellArray>::New();
    if (small)
    {
      vtkSmartPointer<vtkTypeInt32Array> offsets =
        LineOffsets<vtkTypeInt32Array>(this, npairs, this->NumberOfThreads);
      lineOffsets = offsets;
      const size_t need = static_cast<size_t>(2 * npairs) * sizeof(uint32_t);
      // The allocator block that holds the pair list (sphnb may put a small
      // header in front), adopted when the pairs fill most of it.
      const char* p = reinterpret_cast<const char*>(res->pairs);
      void* block = nullptr;
      for (const auto& live : in.Live)
      {
        const char* b = static_cast<const char*>(live.first);
        if (p >= b && p < b + live.second && static_cast<size_t>(b + live.second - p) >= need &&
          live.second <= need + need / 4 + 65536)
        {
          block = live.first;
          break;
        }
      }
      if (offsets && npairs > 0 && block)
      {
        adopt = block;
        in.Adopted = adopt;
        in.AdoptedReleased = false;
      }
      else if (offsets)
      {
        vtkSmartPointer<vtkTypeInt32Array> conn =
          LineConnectivity<vtkTypeInt32Array>(this, res->pairs, npairs, this->NumberOfThreads);
        if (conn)
        {
          lines->SetData(offsets, conn);
        }
        else
        {
          lineOffsets = nullptr;
        }
      }
    }
    else
    {
      vtkSmartPointer<vtkTypeInt64Array> offsets =
        LineOffsets<vtkTypeInt64Array>(this, npairs, this->NumberOfThreads);
      vtkSmartPointer<vtkTypeInt64Array> conn = offsets
        ? LineConnectivity<vtkTypeInt64Array>(this, res->pairs, npairs, this->NumberOfThreads)
        : nullptr;
      if (conn)
      {
        lineOffsets = offsets;
        lines->SetData(offsets, conn);
      }
    }
    if (!lineOffsets)
    {
      sphnb_reset(in.Context); // aborted
      output->Initialize();
      return 1;
    }
  }
  const Clock::time_point tLines = Clock::now();
  this->UsedRadius = radius;
  this->UsedRadiusSource = source;
  this->UsedBackend = sphnb_backend_name(res->backend);
  this->SearchSeconds = res->seconds;
  this->PairCount = npairs;
  const std::string reason = res->backend_reason ? res->backend_reason : "";
  const uint32_t* pairs = res->pairs;
  sphnb_reset(in.Context);
  res = nullptr;
  if (adopt)
  {
    vtkNew<vtkTypeInt32Array> conn;
    if (in.AdoptedReleased)
    {
      vtkTypeInt32* data = const_cast<vtkTypeInt32*>(reinterpret_cast<const vtkTypeInt32*>(pairs));
      if (AdoptBlock(data, adopt))
      {
        conn->SetArray(data, 2 * npairs, 0, vtkAbstractArray::VTK_DATA_ARRAY_USER_DEFINED);
        conn->SetArrayFreeFunction(&FreeAdoptedBlock);
      }
      else
      {
        conn->SetNumberOfValues(2 * npairs);
        std::memcpy(conn->GetPointer(0), pairs, static_cast<size_t>(2 * npairs) * sizeof(uint32_t));
        std::free(adopt);
      }
    }
    else
    {
      // sphnb kept the block (reused it for itself): still intact until the
      // next search, so copy it now.
      conn->SetNumberOfValues(2 * npairs);
      std::memcpy(conn->GetPointer(0), pairs, static_cast<size_t>(2 * npairs) * sizeof(uint32_t));
    }
    in.Adopted = nullptr;
    in.AdoptedReleased = false;
    lines->SetData(vtkTypeInt32Array::SafeDownCast(lineOffsets), conn);
  }
  if (lines)
  {
    output->SetLines(lines);
  }
  const Clock::time_point end = Clock::now();
  this->FilterSeconds = std::chrono::duration<double>(end - start).count();

  vtkFieldData* fd = output->GetFieldData();
  AddDouble(fd, "SPHNeighborsRadius", radius);
  AddString(fd, "SPHNeighborsRadiusSource", source);
  AddString(fd, "SPHNeighborsBackend", this->UsedBackend);
  AddString(fd, "SPHNeighborsBackendReason", reason);
  AddDouble(fd, "SPHNeighborsSearchSeconds", this->SearchSeconds);
  AddDouble(fd, "SPHNeighborsFilterSeconds", this->FilterSeconds);
  // Where the filter's own time goes (bench/plugin_overhead.py reads it).
  vtkNew<vtkDoubleArray> phases;
  phases->SetName("SPHNeighborsFilterPhaseSeconds");
  const char* const phaseNames[] = { "gather", "radius", "search call", "NeighborCount",
    "vertices", "lines", "release" };
  const Clock::time_point stamps[] = { start, tGathered, tRadius, tSearched, tCounts, tVertices,
    tLines, end };
  phases->SetNumberOfComponents(7);
  phases->SetNumberOfTuples(1);
  for (int c = 0; c < 7; ++c)
  {
    phases->SetComponentName(c, phaseNames[c]);
    phases->SetComponent(0, c, std::chrono::duration<double>(stamps[c + 1] - stamps[c]).count());
  }
  fd->AddArray(phases);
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
