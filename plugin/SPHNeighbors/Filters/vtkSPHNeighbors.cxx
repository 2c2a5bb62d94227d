/*
 * vtkSPHNeighbors: the VTK face of the sphnb library.
 *
 * Phases of RequestData (progress fractions in brackets):
 *   1. gather   one point set is used in place (its vtkPoints are shared
 *               with the output and handed to sphnb without a copy when
 *               they are float or double); the leaves of composite data
 *               sets and of several inputs are appended into one
 *               vtkPoints / vtkPointData                             [0]
 *   2. radius   Radius, else SupportFactor x max(h), else 2 x the median
 *               nearest-neighbour distance of a sample of the points
 *   2b. sets    PointSets: one set, one per block (contiguous in the
 *               appended points) or one per value of SetIdArray: the set of
 *               each particle, in the output's order; which sets are
 *               boundary (block name, DualSPHysics Type 0/1); the
 *               activation table from ActivePairs (the library's grammar,
 *               sphnb_parse_table); the mask from MaskArray
 *   2c. halo    on N > 1 ranks only (vtkSPHNeighborsHalo.h): GlobalIds, the
 *               radius and the sets agreed over all ranks, then the
 *               particles of other ranks within the radius appended after
 *               the own ones; every failure until the search is done is
 *               voted on, so that all ranks stop together
 *   3. search   sphnb_search (COUNTS, plus PAIRS when GenerateLines), or
 *               sphnb_search_labelled when a combination is off or a mask
 *               is set (the library groups the sets and gives the results
 *               in the output's order); its phases reported through the
 *               library's progress callback, which also carries the abort
 *               request back                                   [0.02 - 0.8]
 *   4. output   NeighborCount, vertex cells, line cells: the offset and
 *               connectivity arrays are filled directly in chunks (abort is
 *               checked between chunks) and handed to vtkCellArray::SetData;
 *               in parallel the halo's: own points, the halo points the
 *               lines use, ghost flags                         [0.8 - 1]
 * The sphnb context is kept between executions (so a GLSL context is set
 * up once) and its result memory is released after every execution.
 */
#include "vtkSPHNeighbors.h"

#include "vtkAOSDataArrayTemplate.h"
#include "vtkCellArray.h"
#include "vtkCellData.h"
#include "vtkCompositeDataIterator.h"
#include "vtkCompositeDataSet.h"
#include "vtkDataSetAttributes.h"
#include "vtkDoubleArray.h"
#include "vtkFieldData.h"
#include "vtkIdTypeArray.h"
#include "vtkInformation.h"
#include "vtkInformationVector.h"
#include "vtkIntArray.h"
#include "vtkLogger.h"
#include "vtkMultiProcessController.h"
#include "vtkNew.h"
#include "vtkMultiBlockDataSet.h"
#include "vtkObjectFactory.h"
#include "vtkOutputWindow.h"
#include "vtkPartitionedDataSet.h"
#include "vtkPartitionedDataSetCollection.h"
#include "vtkPointData.h"
#include "vtkPointSet.h"
#include "vtkPoints.h"
#include "vtkPolyData.h"
#include "vtkSPHNeighborsHalo.h"
#include "vtkSmartPointer.h"
#include "vtkStreamingDemandDrivenPipeline.h"
#include "vtkStringArray.h"
#include "vtkTypeInt32Array.h"
#include "vtkTypeInt64Array.h"
#include "vtkUnsignedCharArray.h"

#include "sphnb/sphnb.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <sstream>
#include <system_error>
#include <thread>
#include <unordered_map>
#include <vector>

vtkStandardNewMacro(vtkSPHNeighbors);
vtkCxxSetObjectMacro(vtkSPHNeighbors, Controller, vtkMultiProcessController);

// The sphnb context, kept between executions. It allocates with malloc / free
// (the default), so a pair block taken from it (sphnb_take_output) is freed
// with std::free.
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

// Pair lists adopted as line connectivity: data pointer -> malloc block.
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

// The pair block taken from sphnb as 32-bit line connectivity, without a
// copy: `block` (malloc'd, `data` inside it) is freed once by the array.
vtkSmartPointer<vtkTypeInt32Array> AdoptPairs(void* data, void* block, vtkIdType npairs)
{
  vtkSmartPointer<vtkTypeInt32Array> conn = vtkSmartPointer<vtkTypeInt32Array>::New();
  vtkTypeInt32* values = static_cast<vtkTypeInt32*>(data);
  if (AdoptBlock(values, block))
  {
    conn->SetArray(values, 2 * npairs, 0, vtkAbstractArray::VTK_DATA_ARRAY_USER_DEFINED);
    conn->SetArrayFreeFunction(&FreeAdoptedBlock);
  }
  else
  {
    conn->SetNumberOfValues(2 * npairs);
    std::memcpy(conn->GetPointer(0), values, static_cast<size_t>(2 * npairs) * sizeof(uint32_t));
    std::free(block);
  }
  return conn;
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

// The bounding box of n packed xyz points.
template <typename T>
void PointBounds(const T* x, vtkIdType n, double lo[3], double hi[3])
{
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
}

// The first cell size of the spacing estimate for n points in the box, and
// the box's largest extent; 0 when the box is a point.
double FirstCell(const double lo[3], const double hi[3], double n, double& largest)
{
  double volume = 1.0;
  largest = 0.0;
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
  const double c = 1.5 * std::pow(volume / n, 1.0 / dims);
  return std::max(c, largest * 1e-12); // cell indices stay far inside long long
}

// `samples` indices spread evenly over [0, n).
std::vector<vtkIdType> EvenSamples(vtkIdType n, vtkIdType samples)
{
  std::vector<vtkIdType> ids(static_cast<size_t>(samples));
  for (vtkIdType k = 0; k < samples; ++k)
  {
    ids[static_cast<size_t>(k)] = (k * n) / samples;
  }
  return ids;
}

// One attempt of the spacing estimate: `nn` gets the distance from each
// particle of `ids` to its nearest other one among the n of x, ignoring
// coincident ones, when it is at most c (exact), else infinity. Only the
// cells (size c, origin lo) around the samples are binned, in one pass over
// the points. Returns how many are resolved.
template <typename T>
size_t NearestWithin(const T* x, vtkIdType n, const std::vector<vtkIdType>& ids,
  const double lo[3], double c, std::vector<double>& nn)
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
  nn.clear();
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
  return resolved;
}

// Median distance from `samples` particles (evenly spread over the index
// range) to their nearest other particle, ignoring coincident ones; 0 when
// every sampled particle coincides with another. c starts from the bounding
// box; a nearest neighbour found within c is exact, the others are "farther
// than c", and c doubles until more than half of the samples are resolved,
// so the median is exact. Positions must be finite.
template <typename T>
double MedianSpacing(const T* x, vtkIdType n, vtkIdType samples)
{
  double lo[3], hi[3], largest = 0.0;
  PointBounds(x, n, lo, hi);
  double c = FirstCell(lo, hi, static_cast<double>(n), largest);
  if (c == 0.0)
  {
    return 0.0;
  }
  const std::vector<vtkIdType> ids = EvenSamples(n, samples);
  std::vector<double> nn;
  for (int attempt = 0; attempt < 64; ++attempt, c *= 2.0)
  {
    const size_t resolved = NearestWithin(x, n, ids, lo, c, nn);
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

// The own points sampled by the parallel spacing estimate. When the
// GlobalIds number all N points 0 .. N-1: those whose id is one of the
// serial estimate's samples, floor(k N / S), S = min(N, samples), so that
// with GlobalIds in the serial order (an index partition, ids generated or
// read) the samples are the serial ones. Otherwise each rank's share of the
// samples, evenly over its index range.
std::vector<vtkIdType> ParallelSamples(
  vtkSPHNeighborsHalo& halo, vtkDataArray* gids, vtkIdType n, vtkIdType total, vtkIdType samples)
{
  double range[2] = { VTK_DOUBLE_MAX, -VTK_DOUBLE_MAX };
  if (gids && n > 0)
  {
    gids->GetRange(range, 0);
  }
  const bool numbered =
    halo.Min(range[0]) == 0.0 && halo.Max(range[1]) == static_cast<double>(total - 1);
  if (!numbered)
  {
    const double share = static_cast<double>(samples) * static_cast<double>(n) / total;
    return EvenSamples(
      n, n == 0 ? 0 : std::max<vtkIdType>(1, std::min<vtkIdType>(n, static_cast<vtkIdType>(share))));
  }
  const unsigned long long N = static_cast<unsigned long long>(total);
  const unsigned long long S = static_cast<unsigned long long>(std::min(total, samples));
  std::vector<vtkIdType> ids;
  for (vtkIdType i = 0; i < n; ++i)
  {
    const unsigned long long g = static_cast<unsigned long long>(gids->GetComponent(i, 0));
    const unsigned long long k = (g * S + N - 1) / N; // the first k with k N / S >= g
    if (k < S && k * N / S == g)
    {
      ids.push_back(i);
    }
  }
  return ids;
}

// Parallel (collective): MedianSpacing over the points of all ranks, with
// the samples of ParallelSamples; each attempt uses the same c on every rank
// (from the box and count of all) and a halo of reach c, so every distance
// found is exact; the median of all samples' distances once more than half
// of them are resolved. `used` = the samples of all ranks. The serial
// estimate when the samples are the serial ones.
double ParallelMedianSpacing(vtkSPHNeighborsHalo& halo, vtkPoints* own, vtkDataArray* gids,
  vtkIdType samples, vtkIdType& used)
{
  const vtkIdType n = own ? own->GetNumberOfPoints() : 0;
  double lo[3] = { VTK_DOUBLE_MAX, VTK_DOUBLE_MAX, VTK_DOUBLE_MAX };
  double hi[3] = { -VTK_DOUBLE_MAX, -VTK_DOUBLE_MAX, -VTK_DOUBLE_MAX };
  if (n > 0)
  {
    double b[6];
    own->GetBounds(b);
    for (int a = 0; a < 3; ++a)
    {
      lo[a] = b[2 * a];
      hi[a] = b[2 * a + 1];
    }
  }
  for (int a = 0; a < 3; ++a)
  {
    lo[a] = halo.Min(lo[a]);
    hi[a] = halo.Max(hi[a]);
  }
  const vtkIdType total = static_cast<vtkIdType>(halo.Sum(n));
  double largest = 0.0;
  double c = FirstCell(lo, hi, static_cast<double>(total), largest);
  const std::vector<vtkIdType> ids = ParallelSamples(halo, gids, n, total, samples);
  used = static_cast<vtkIdType>(halo.Sum(static_cast<long long>(ids.size())));
  if (c == 0.0)
  {
    return 0.0;
  }
  vtkNew<vtkPointData> positionsOnly;
  std::vector<double> nn;
  for (int attempt = 0; attempt < 64; ++attempt, c *= 2.0)
  {
    halo.Exchange(own, positionsOnly, c);
    vtkDataArray* xyz = halo.Points()->GetData();
    const vtkIdType all = halo.Points()->GetNumberOfPoints();
    size_t resolved = 0;
    nn.clear();
    if (auto* f = vtkAOSDataArrayTemplate<float>::FastDownCast(xyz))
    {
      resolved = all > 0 ? NearestWithin(f->GetPointer(0), all, ids, lo, c, nn) : 0;
    }
    else if (all > 0)
    {
      vtkSmartPointer<vtkAOSDataArrayTemplate<double>> d =
        vtkAOSDataArrayTemplate<double>::FastDownCast(xyz);
      if (!d)
      {
        d = vtkSmartPointer<vtkDoubleArray>::New();
        d->DeepCopy(xyz);
      }
      resolved = NearestWithin(d->GetPointer(0), all, ids, lo, c, nn);
    }
    const long long found = halo.Sum(static_cast<long long>(resolved));
    if (2 * found > used)
    {
      std::vector<double> every = halo.GatherValues(nn);
      const size_t mid = every.size() / 2;
      std::nth_element(
        every.begin(), every.begin() + static_cast<std::ptrdiff_t>(mid), every.end());
      return every[mid];
    }
    if (c > 2.0 * largest && found == 0)
    {
      return 0.0;
    }
  }
  return 0.0;
}

// A non-empty point-set leaf of the input and the block it belongs to (a
// leaf of a multiblock, a partitioned data set with all its partitions, or
// one input connection): the unit of PointSets = One set per block.
struct Leaf
{
  vtkPointSet* Data;
  std::string Name; // names of the block and its parents, "/"-joined
  int Block;
};

std::string JoinName(const std::string& parent, const char* child)
{
  if (!child || !*child)
  {
    return parent;
  }
  return parent.empty() ? std::string(child) : parent + "/" + child;
}

const char* MetaName(vtkInformation* md)
{
  return md && md->Has(vtkCompositeDataSet::NAME()) ? md->Get(vtkCompositeDataSet::NAME()) : nullptr;
}

// Depth first, in vtkCompositeDataIterator's order. block < 0: every point
// set found opens a block of its own. False (with `error`) for a leaf that
// holds points and is not a point set.
bool CollectLeaves(vtkDataObject* obj, const std::string& name, int block, int& nextBlock,
  std::vector<Leaf>& leaves, std::string& error)
{
  if (!obj)
  {
    return true;
  }
  if (vtkPointSet* ps = vtkPointSet::SafeDownCast(obj))
  {
    const int b = block >= 0 ? block : nextBlock++;
    if (ps->GetNumberOfPoints() > 0)
    {
      leaves.push_back({ ps, name, b });
    }
    return true;
  }
  if (vtkPartitionedDataSet* pds = vtkPartitionedDataSet::SafeDownCast(obj))
  {
    const int b = block >= 0 ? block : nextBlock++;
    for (unsigned int i = 0; i < pds->GetNumberOfPartitions(); ++i)
    {
      if (!CollectLeaves(pds->GetPartitionAsDataObject(i), name, b, nextBlock, leaves, error))
      {
        return false;
      }
    }
    return true;
  }
  if (vtkMultiBlockDataSet* mb = vtkMultiBlockDataSet::SafeDownCast(obj))
  {
    for (unsigned int i = 0; i < mb->GetNumberOfBlocks(); ++i)
    {
      const char* child = mb->HasMetaData(i) ? MetaName(mb->GetMetaData(i)) : nullptr;
      if (!CollectLeaves(mb->GetBlock(i), JoinName(name, child), block, nextBlock, leaves, error))
      {
        return false;
      }
    }
    return true;
  }
  if (vtkPartitionedDataSetCollection* pdc = vtkPartitionedDataSetCollection::SafeDownCast(obj))
  {
    for (unsigned int i = 0; i < pdc->GetNumberOfPartitionedDataSets(); ++i)
    {
      const char* child = pdc->HasMetaData(i) ? MetaName(pdc->GetMetaData(i)) : nullptr;
      if (!CollectLeaves(
            pdc->GetPartitionedDataSet(i), JoinName(name, child), block, nextBlock, leaves, error))
      {
        return false;
      }
    }
    return true;
  }
  if (vtkCompositeDataSet* cds = vtkCompositeDataSet::SafeDownCast(obj))
  {
    vtkSmartPointer<vtkCompositeDataIterator> it;
    it.TakeReference(cds->NewIterator());
    it->SkipEmptyNodesOn();
    for (it->InitTraversal(); !it->IsDoneWithTraversal(); it->GoToNextItem())
    {
      const char* child = it->HasCurrentMetaData() ? MetaName(it->GetCurrentMetaData()) : nullptr;
      if (!CollectLeaves(
            it->GetCurrentDataObject(), JoinName(name, child), block, nextBlock, leaves, error))
      {
        return false;
      }
    }
    return true;
  }
  vtkDataSet* ds = vtkDataSet::SafeDownCast(obj);
  if (ds && ds->GetNumberOfPoints() == 0)
  {
    return true;
  }
  error = std::string("block ") + (name.empty() ? std::string() : "'" + name + "' ") + "is a " +
    obj->GetClassName() +
    ", not a point set: SPH Neighbors needs particles (vtkPolyData, vtkUnstructuredGrid, "
    "...); convert tables with Table To Points";
  return false;
}

// Appends the points and the common point arrays of the leaves (one leaf is
// used in place).
void AppendLeaves(const std::vector<Leaf>& leaves, vtkSmartPointer<vtkPoints>& points,
  vtkSmartPointer<vtkDataSetAttributes>& pointData)
{
  if (leaves.empty())
  {
    return;
  }
  if (leaves.size() == 1)
  {
    points = leaves[0].Data->GetPoints();
    pointData = leaves[0].Data->GetPointData();
    return;
  }
  vtkIdType total = 0;
  int type = VTK_FLOAT;
  for (const Leaf& leaf : leaves)
  {
    total += leaf.Data->GetNumberOfPoints();
    if (leaf.Data->GetPoints()->GetDataType() != VTK_FLOAT)
    {
      type = VTK_DOUBLE;
    }
  }
  points = vtkSmartPointer<vtkPoints>::New();
  points->SetDataType(type);
  points->SetNumberOfPoints(total);
  vtkDataSetAttributes::FieldList fields(static_cast<int>(leaves.size()));
  for (const Leaf& leaf : leaves)
  {
    fields.IntersectFieldList(leaf.Data->GetPointData());
  }
  vtkSmartPointer<vtkPointData> pd = vtkSmartPointer<vtkPointData>::New();
  pd->CopyAllocate(fields, total);
  vtkIdType offset = 0;
  for (size_t i = 0; i < leaves.size(); ++i)
  {
    const vtkIdType m = leaves[i].Data->GetNumberOfPoints();
    points->GetData()->InsertTuples(offset, m, 0, leaves[i].Data->GetPoints()->GetData());
    pd->CopyData(fields, leaves[i].Data->GetPointData(), static_cast<int>(i), offset, m, 0);
    offset += m;
  }
  pointData = pd;
}

bool IsIntegerArray(vtkDataArray* a)
{
  switch (a->GetDataType())
  {
    case VTK_CHAR:
    case VTK_SIGNED_CHAR:
    case VTK_UNSIGNED_CHAR:
    case VTK_SHORT:
    case VTK_UNSIGNED_SHORT:
    case VTK_INT:
    case VTK_UNSIGNED_INT:
    case VTK_LONG:
    case VTK_UNSIGNED_LONG:
    case VTK_LONG_LONG:
    case VTK_UNSIGNED_LONG_LONG:
    case VTK_ID_TYPE:
      return true;
    default:
      return false;
  }
}

// DualSPHysics' particle type array: "Type", one integer component, values
// 0 (fixed boundary), 1 (moving boundary), 2 (floating), 3 (fluid).
vtkDataArray* DualSPHysicsType(vtkDataSetAttributes* pd)
{
  if (!pd)
  {
    return nullptr;
  }
  for (int i = 0; i < pd->GetNumberOfArrays(); ++i)
  {
    vtkDataArray* a = pd->GetArray(i);
    if (a && a->GetName() && Lower(a->GetName()) == "type" && a->GetNumberOfComponents() == 1 &&
      IsIntegerArray(a) && a->GetNumberOfTuples() > 0)
    {
      double range[2];
      a->GetRange(range, 0);
      if (range[0] >= 0.0 && range[1] <= 3.0)
      {
        return a;
      }
    }
  }
  return nullptr;
}

// Whether particles [b, e) of `type` are all boundary (0 or 1) ones.
bool AllBoundaryType(vtkDataArray* type, vtkIdType b, vtkIdType e)
{
  if (!type || b >= e)
  {
    return false;
  }
  for (vtkIdType i = b; i < e; ++i)
  {
    if (type->GetComponent(i, 0) > 1.0)
    {
      return false;
    }
  }
  return true;
}

bool NameSaysBoundary(const std::string& name)
{
  return Lower(name.c_str()).find("bound") != std::string::npos;
}

// The point sets of one execution, in the library's order (blocks in input
// order; set-id values in order of first appearance), and what is searched.
struct SetPlan
{
  std::vector<int> Ids;                // set id of each set
  std::vector<long long> Keys;         // block index / set-id value (agreed across ranks)
  std::vector<std::string> Names;      // what the set is
  std::vector<std::string> Boundary;   // why it is boundary; "" if not
  std::vector<vtkIdType> Sizes;        // particles in each set
  std::vector<int> Of;                 // set of each particle, output order (empty: one set)
  std::vector<uint8_t> Active;         // [q * S + c]
  std::string ActiveSource;            // where the table came from
  bool AutoOff = false;                // Auto switched boundary -> boundary off
  std::vector<uint8_t> Mask;           // SPHNB_MASK_* per particle, output order; empty: none
  vtkIdType MaskedOut = 0;
  std::string Notes;                   // warnings (unknown ids in ActivePairs)
};

const char* DualSPHysicsTypeName(int v)
{
  switch (v)
  {
    case 0:
      return "fixed boundary";
    case 1:
      return "moving boundary";
    case 2:
      return "floating";
    case 3:
      return "fluid";
    default:
      return "";
  }
}

// Names a one-component integer point array can have as a set id (Auto).
const char* const SetIdNames[] = { "type", "particletype", "particle_type", "mk", "pointset" };

// The activation table of plan's sets from ActivePairs, in the library's
// grammar (sphnb_parse_table); false with `error` for unreadable text.
bool PlanTable(const char* activeText, SetPlan& plan, std::ostringstream& notes, std::string& error)
{
  const size_t S = plan.Ids.size();
  plan.AutoOff = false;
  std::vector<int64_t> ids(plan.Ids.begin(), plan.Ids.end());
  const int64_t none = 0;
  std::vector<uint8_t> table(S ? S * S : 1, 1);
  sphnb_table_kind kind = SPHNB_TABLE_DEFAULT;
  int unmatched = 0;
  char message[512];
  // No particles, no sets: the text is still checked.
  if (sphnb_parse_table(activeText, S ? ids.data() : &none, S ? static_cast<int>(S) : 1,
        table.data(), &kind, &unmatched, message, sizeof message) != SPHNB_OK)
  {
    error = std::string("ActivePairs '") + activeText + "': " + message;
    return false;
  }
  plan.Active.assign(S * S, 1);
  if (kind == SPHNB_TABLE_DEFAULT)
  {
    bool anyBoundary = false, anyOther = false;
    for (const std::string& why : plan.Boundary)
    {
      (why.empty() ? anyOther : anyBoundary) = true;
    }
    if (anyBoundary && anyOther)
    {
      for (size_t q = 0; q < S; ++q)
      {
        for (size_t c = 0; c < S; ++c)
        {
          if (!plan.Boundary[q].empty() && !plan.Boundary[c].empty())
          {
            plan.Active[q * S + c] = 0;
          }
        }
      }
      plan.AutoOff = true;
      plan.ActiveSource = "Auto: every combination except boundary -> boundary";
    }
    else
    {
      plan.ActiveSource = "Auto: every combination (no boundary set told apart from others)";
    }
  }
  else if (kind == SPHNB_TABLE_ALL)
  {
    plan.ActiveSource = "All: every combination";
  }
  else
  {
    if (S)
    {
      plan.Active.assign(table.begin(), table.end());
    }
    if (unmatched)
    {
      notes << "ActivePairs: " << message << " in the data; ";
    }
    plan.ActiveSource = std::string("ActivePairs '") + activeText + "'";
  }
  return true;
}

// Fills `plan` from the properties; false with `error` for a property that
// cannot be applied.
bool PlanSets(int mode, const char* setIdName, const char* activeText, const char* maskName,
  const std::vector<Leaf>& leaves, vtkDataSetAttributes* pd, vtkIdType n, SetPlan& plan,
  std::string& error)
{
  plan = SetPlan();
  std::ostringstream notes;
  if (mode == vtkSPHNeighbors::POINT_SETS_BLOCKS && !leaves.empty())
  {
    std::vector<int> blockSet;  // block of each set
    std::vector<bool> typeAll; // every leaf of the set is DualSPHysics boundary
    plan.Of.reserve(static_cast<size_t>(n));
    for (const Leaf& leaf : leaves)
    {
      const vtkIdType m = leaf.Data->GetNumberOfPoints();
      if (m == 0)
      {
        continue;
      }
      if (blockSet.empty() || leaf.Block != blockSet.back())
      {
        const int s = static_cast<int>(plan.Ids.size());
        if (s >= SPHNB_MAX_SETS)
        {
          error = "more than " + std::to_string(SPHNB_MAX_SETS) +
            " blocks hold particles; sphnb searches at most " + std::to_string(SPHNB_MAX_SETS) +
            " point sets: group them, or use PointSets 'All as one set' or 'Set id array'";
          return false;
        }
        blockSet.push_back(leaf.Block);
        plan.Keys.push_back(leaf.Block);
        plan.Ids.push_back(s);
        plan.Names.push_back(leaf.Name.empty() ? "block " + std::to_string(s) : leaf.Name);
        plan.Sizes.push_back(0);
        typeAll.push_back(true);
      }
      const size_t s = plan.Ids.size() - 1;
      if (!AllBoundaryType(DualSPHysicsType(leaf.Data->GetPointData()), 0, m))
      {
        typeAll[s] = false;
      }
      plan.Sizes[s] += m;
      plan.Of.insert(plan.Of.end(), static_cast<size_t>(m), static_cast<int>(s));
    }
    for (size_t s = 0; s < plan.Ids.size(); ++s)
    {
      plan.Boundary.push_back(
        NameSaysBoundary(plan.Names[s]) ? "block name" : typeAll[s] ? "Type 0/1" : "");
    }
  }
  else if (mode == vtkSPHNeighbors::POINT_SETS_ARRAY && n > 0)
  {
    vtkDataArray* ids = nullptr;
    if (!IsAutoName(setIdName))
    {
      ids = pd ? pd->GetArray(setIdName) : nullptr;
      if (!ids)
      {
        error = std::string("SetIdArray '") + setIdName +
          "' is not a point array of the input (for several blocks: of all of them)";
        return false;
      }
    }
    else
    {
      for (const char* want : SetIdNames)
      {
        for (int i = 0; pd && i < pd->GetNumberOfArrays() && !ids; ++i)
        {
          vtkDataArray* a = pd->GetArray(i);
          if (a && a->GetName() && Lower(a->GetName()) == want && a->GetNumberOfComponents() == 1 &&
            IsIntegerArray(a))
          {
            ids = a;
          }
        }
      }
      if (!ids)
      {
        error = "PointSets is 'Set id array' and SetIdArray is Auto, but the input has no "
                "integer point array named Type, ParticleType, Mk or PointSet: choose SetIdArray";
        return false;
      }
    }
    if (ids->GetNumberOfComponents() != 1)
    {
      error = std::string("SetIdArray '") + ids->GetName() + "' has " +
        std::to_string(ids->GetNumberOfComponents()) + " components, not 1";
      return false;
    }
    plan.Of.resize(static_cast<size_t>(n));
    long long lastValue = 0;
    int lastSet = -1;
    for (vtkIdType i = 0; i < n; ++i)
    {
      const double v = ids->GetComponent(i, 0);
      if (!(v == std::floor(v)) || v < VTK_INT_MIN || v > VTK_INT_MAX)
      {
        error = std::string("SetIdArray '") + ids->GetName() + "' holds " + std::to_string(v) +
          " at particle " + std::to_string(i) + ": set ids must be integers (use Type or Mk)";
        return false;
      }
      const long long value = static_cast<long long>(v);
      if (lastSet < 0 || value != lastValue)
      {
        lastSet = -1;
        for (size_t s = 0; s < plan.Ids.size(); ++s)
        {
          if (plan.Ids[s] == value)
          {
            lastSet = static_cast<int>(s);
            break;
          }
        }
        if (lastSet < 0)
        {
          if (plan.Ids.size() >= SPHNB_MAX_SETS)
          {
            error = std::string("SetIdArray '") + ids->GetName() + "' has more than " +
              std::to_string(SPHNB_MAX_SETS) + " distinct values; sphnb searches at most " +
              std::to_string(SPHNB_MAX_SETS) + " point sets (Type or Mk have few)";
            return false;
          }
          lastSet = static_cast<int>(plan.Ids.size());
          plan.Ids.push_back(static_cast<int>(value));
          plan.Keys.push_back(value);
          plan.Sizes.push_back(0);
        }
        lastValue = value;
      }
      plan.Of[static_cast<size_t>(i)] = lastSet;
      ++plan.Sizes[static_cast<size_t>(lastSet)];
    }
    vtkDataArray* type = DualSPHysicsType(pd);
    const bool isType = type == ids;
    std::vector<bool> boundary(plan.Ids.size(), type != nullptr);
    for (vtkIdType i = 0; type && i < n; ++i)
    {
      if (type->GetComponent(i, 0) > 1.0)
      {
        boundary[static_cast<size_t>(plan.Of[static_cast<size_t>(i)])] = false;
      }
    }
    for (size_t s = 0; s < plan.Ids.size(); ++s)
    {
      std::string name = std::string(ids->GetName()) + " = " + std::to_string(plan.Ids[s]);
      if (isType && *DualSPHysicsTypeName(plan.Ids[s]))
      {
        name += std::string(" (") + DualSPHysicsTypeName(plan.Ids[s]) + ")";
      }
      plan.Names.push_back(name);
      plan.Boundary.push_back(boundary[s] ? "Type 0/1" : "");
    }
  }
  else if (n > 0)
  {
    plan.Ids.push_back(0);
    plan.Keys.push_back(0);
    plan.Names.push_back("all points");
    plan.Sizes.push_back(n);
    plan.Boundary.push_back(std::string());
  }
  if (!PlanTable(activeText, plan, notes, error))
  {
    return false;
  }

  // The mask.
  if (!IsAutoName(maskName) && n > 0)
  {
    vtkDataArray* m = pd ? pd->GetArray(maskName) : nullptr;
    if (!m)
    {
      error = std::string("MaskArray '") + maskName +
        "' is not a point array of the input (for several blocks: of all of them)";
      return false;
    }
    plan.Mask.resize(static_cast<size_t>(n));
    for (vtkIdType i = 0; i < n; ++i)
    {
      const bool on = m->GetComponent(i, 0) != 0.0;
      plan.Mask[static_cast<size_t>(i)] =
        on ? static_cast<uint8_t>(SPHNB_MASK_QUERY | SPHNB_MASK_CANDIDATE) : uint8_t(0);
      plan.MaskedOut += on ? 0 : 1;
    }
  }
  plan.Notes = notes.str();
  return true;
}

// Parallel: the sets of every rank as one list, the same on all ranks
// (collective). A rank's sets are keyed by block index (One set per block) or
// set-id value; the list is their union, blocks in input order (numbered 0, 1,
// ... among the blocks that hold particles on some rank, as in serial),
// values in order of first appearance rank after rank. A set is boundary when
// its block name says so, or when every rank holding it says Type 0/1. Each
// particle's set is renumbered and the table rebuilt from the whole list.
bool AgreeOnSets(vtkSPHNeighborsHalo& halo, int mode, const char* activeText, SetPlan& plan,
  std::string& error)
{
  std::ostringstream mine;
  for (size_t s = 0; s < plan.Ids.size(); ++s)
  {
    std::string name = plan.Names[s];
    std::replace(name.begin(), name.end(), '\t', ' ');
    std::replace(name.begin(), name.end(), '\n', ' ');
    mine << plan.Keys[s] << '\t' << plan.Sizes[s] << '\t' << plan.Boundary[s] << '\t' << name
         << '\n';
  }
  SetPlan all;
  std::vector<size_t> local; // global index of each of this rank's sets
  const std::vector<std::string> ranks = halo.GatherText(mine.str());
  for (size_t r = 0; r < ranks.size(); ++r)
  {
    std::istringstream in(ranks[r]);
    std::string line;
    while (std::getline(in, line))
    {
      std::istringstream fields(line);
      std::string key, size, boundary, name;
      std::getline(fields, key, '\t');
      std::getline(fields, size, '\t');
      std::getline(fields, boundary, '\t');
      std::getline(fields, name);
      const long long k = std::stoll(key);
      const size_t g = static_cast<size_t>(
        std::find(all.Keys.begin(), all.Keys.end(), k) - all.Keys.begin());
      if (g == all.Keys.size())
      {
        all.Keys.push_back(k);
        all.Sizes.push_back(0);
        all.Names.push_back(name);
        all.Boundary.push_back(boundary);
      }
      all.Sizes[g] += static_cast<vtkIdType>(std::stoll(size));
      std::string& why = all.Boundary[g];
      if (boundary == "block name" || (why != "block name" && why != boundary))
      {
        why = boundary == "block name" ? boundary : std::string();
      }
      if (static_cast<int>(r) == halo.Rank())
      {
        local.push_back(g);
      }
    }
  }
  if (all.Keys.size() > SPHNB_MAX_SETS)
  {
    error = "the ranks hold " + std::to_string(all.Keys.size()) +
      " point sets together; sphnb searches at most " + std::to_string(SPHNB_MAX_SETS);
    return false;
  }
  // Blocks in input order; values as they came.
  std::vector<size_t> order(all.Keys.size());
  for (size_t g = 0; g < order.size(); ++g)
  {
    order[g] = g;
  }
  if (mode == vtkSPHNeighbors::POINT_SETS_BLOCKS)
  {
    std::sort(order.begin(), order.end(),
      [&](size_t a, size_t b) { return all.Keys[a] < all.Keys[b]; });
  }
  std::vector<int> rankOf(order.size()); // position of each set in `order`
  SetPlan merged = plan;
  merged.Ids.clear();
  merged.Keys.clear();
  merged.Names.clear();
  merged.Boundary.clear();
  merged.Sizes.clear();
  for (size_t k = 0; k < order.size(); ++k)
  {
    const size_t g = order[k];
    rankOf[g] = static_cast<int>(k);
    const bool blocks = mode == vtkSPHNeighbors::POINT_SETS_BLOCKS;
    merged.Ids.push_back(static_cast<int>(blocks ? static_cast<long long>(k) : all.Keys[g]));
    merged.Keys.push_back(all.Keys[g]);
    merged.Names.push_back(all.Names[g]);
    merged.Boundary.push_back(all.Boundary[g]);
    merged.Sizes.push_back(all.Sizes[g]);
  }
  for (int& set : merged.Of)
  {
    set = rankOf[local[static_cast<size_t>(set)]];
  }
  std::ostringstream notes;
  if (!PlanTable(activeText, merged, notes, error))
  {
    return false;
  }
  merged.Notes = notes.str();
  plan = merged;
  return true;
}

// "set 0 'fluid' (592 particles), set 1 'bound' (2193 particles, boundary:
// block name); searched 0->0, 0->1, 1->0; not searched 1->1 [source]; mask".
std::string DescribePlan(const SetPlan& plan, const char* maskName)
{
  std::ostringstream s;
  const size_t S = plan.Ids.size();
  s << "SPH Neighbors point sets: ";
  for (size_t k = 0; k < S; ++k)
  {
    s << (k ? ", " : "") << "set " << plan.Ids[k] << " '" << plan.Names[k] << "' ("
      << plan.Sizes[k] << " particles" << (plan.Boundary[k].empty() ? "" : ", boundary: ")
      << plan.Boundary[k] << ")";
  }
  std::ostringstream on, off;
  for (size_t q = 0; q < S; ++q)
  {
    for (size_t c = 0; c < S; ++c)
    {
      std::ostringstream& o = plan.Active[q * S + c] ? on : off;
      o << (o.tellp() > 0 ? ", " : "") << plan.Ids[q] << "->" << plan.Ids[c];
    }
  }
  s << "; searched (query->candidate): " << (on.tellp() > 0 ? on.str() : std::string("none"));
  if (off.tellp() > 0)
  {
    s << "; not searched: " << off.str();
  }
  s << " [" << plan.ActiveSource << "]";
  if (!plan.Mask.empty())
  {
    s << "; MaskArray '" << maskName << "': " << plan.MaskedOut << " particles inactive";
  }
  return s.str();
}
} // namespace

//------------------------------------------------------------------------------
vtkSPHNeighbors::vtkSPHNeighbors()
  : Radius(0.0)
  , SmoothingLengthArray(nullptr)
  , SupportFactor(2.0)
  , NeighborDefinition(DEFINITION_FIXED_RADIUS)
  , StrictInequality(0)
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
int vtkSPHNeighbors::FillInputPortInformation(int, vtkInformation* info)
{
  info->Set(vtkAlgorithm::INPUT_REQUIRED_DATA_TYPE(), "vtkPointSet");
  info->Append(vtkAlgorithm::INPUT_REQUIRED_DATA_TYPE(), "vtkCompositeDataSet");
  info->Set(vtkAlgorithm::INPUT_IS_REPEATABLE(), 1);
  return 1;
}

//------------------------------------------------------------------------------
vtkDataArray* vtkSPHNeighbors::FindSmoothingLength(vtkDataSetAttributes* pointData)
{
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
  return h;
}

//------------------------------------------------------------------------------
bool vtkSPHNeighbors::ChooseRadius(const sphnb_positions& pos, vtkPoints* points,
  vtkDataSetAttributes* pointData, vtkSPHNeighborsHalo* halo, double& radius, std::string& source)
{
  // In parallel every rank takes part in the same reductions, with or
  // without points, and reaches the same radius; rank 0 reports it.
  const bool report = !halo || halo->Rank() == 0;
  if (halo && pos.count == 0)
  {
    pointData = nullptr; // no h and no spacing to contribute
  }
  // 1. A smoothing-length array: the named one, else the usual names.
  vtkDataArray* h = this->FindSmoothingLength(pointData);
  double range[2] = { 0.0, 0.0 };
  bool haveH = h != nullptr;
  if (h)
  {
    h->GetFiniteRange(range, 0);
  }
  if (halo)
  {
    // The range over all ranks: the serial one.
    range[0] = halo->Min(h ? range[0] : VTK_DOUBLE_MAX);
    range[1] = halo->Max(h ? range[1] : -VTK_DOUBLE_MAX);
    haveH = halo->Max(h ? 1.0 : 0.0) > 0.0;
  }
  if (haveH)
  {
    const char* hName = h ? h->GetName() : "h";
    if (std::isfinite(range[1]) && range[1] > 0.0)
    {
      radius = this->SupportFactor * range[1];
      std::ostringstream s;
      s << "SupportFactor " << this->SupportFactor << " x max(" << hName
        << ") = " << this->SupportFactor << " x " << range[1];
      if (range[0] < range[1])
      {
        s << " (h varies from " << range[0] << "; the largest is used)";
      }
      source = s.str();
      if (report)
      {
        vtkWarningMacro(<< "Radius 0: chose radius " << radius << " = " << source);
      }
      return true;
    }
    if (report)
    {
      vtkWarningMacro(<< "smoothing-length array '" << hName
                      << "' has no positive finite value; estimating the particle spacing");
    }
  }

  // 2. Twice the typical particle spacing.
  const vtkIdType n = static_cast<vtkIdType>(pos.count);
  bool finite = pos.type == SPHNB_FLOAT32
    ? AllFinite(static_cast<const float*>(pos.data), n)
    : AllFinite(static_cast<const double*>(pos.data), n);
  vtkIdType samples = std::min<vtkIdType>(n, this->SpacingSampleSize);
  double spacing = 0.0;
  vtkIdType total = n;
  if (halo)
  {
    // Each rank samples its own points, their nearest neighbours are found
    // among everybody's (ParallelMedianSpacing).
    finite = halo->Agree(finite);
    total = static_cast<vtkIdType>(halo->Sum(n));
    if (finite && total >= 2)
    {
      spacing = ParallelMedianSpacing(*halo, points, pointData ? pointData->GetGlobalIds() : nullptr,
        this->SpacingSampleSize, samples);
    }
  }
  else if (finite && n >= 2)
  {
    spacing = pos.type == SPHNB_FLOAT32
      ? MedianSpacing(static_cast<const float*>(pos.data), n, samples)
      : MedianSpacing(static_cast<const double*>(pos.data), n, samples);
  }
  if (!finite)
  {
    // The library's validation reports the first such position.
    radius = 1.0;
    source = "none (positions not finite)";
    return true;
  }
  if (total < 2 || samples == 0)
  {
    radius = 1.0;
    source = "1 (fewer than 2 points: no spacing to measure)";
    if (report)
    {
      vtkWarningMacro(<< "Radius 0: chose radius 1 (fewer than 2 points"
                      << (halo ? " on every rank" : "") << ")");
    }
    return true;
  }
  if (!(spacing > 0.0) || !std::isfinite(spacing))
  {
    vtkErrorMacro(<< "Radius 0 and every sampled particle coincides with another: "
                  << "no spacing to choose a radius from; set Radius > 0");
    return false;
  }
  radius = 2.0 * spacing;
  std::ostringstream s;
  s << "2 x median nearest-neighbour distance " << spacing << " (" << samples
    << " sampled particles";
  if (halo)
  {
    s << " from " << halo->Size() << " ranks";
  }
  s << "; no smoothing-length array)";
  source = s.str();
  if (report)
  {
    vtkWarningMacro(<< "Radius 0: chose radius " << radius << " = " << source);
  }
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
  this->UsedSetIds.clear();
  this->UsedActivePairs.clear();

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
  vtkSmartPointer<vtkPoints> points;
  vtkSmartPointer<vtkDataSetAttributes> pointData;
  std::vector<Leaf> leaves;
  const int nInputs = inputVector[0]->GetNumberOfInformationObjects();
  int nextBlock = 0;
  for (int k = 0; k < nInputs; ++k)
  {
    vtkDataObject* obj = vtkDataObject::GetData(inputVector[0], k);
    if (!obj)
    {
      continue;
    }
    const std::string name = nInputs > 1 ? "input " + std::to_string(k) : std::string("input");
    std::string error;
    if (vtkPointSet* ps = vtkPointSet::SafeDownCast(obj))
    {
      if (nInputs == 1)
      {
        points = ps->GetPoints(); // used in place, even when empty
        pointData = ps->GetPointData();
      }
      if (ps->GetNumberOfPoints() > 0)
      {
        leaves.push_back({ ps, name, nextBlock });
      }
      ++nextBlock;
    }
    else if (vtkCompositeDataSet::SafeDownCast(obj))
    {
      if (!CollectLeaves(obj, nInputs > 1 ? name : std::string(), -1, nextBlock, leaves, error))
      {
        vtkErrorMacro(<< error);
        return fail(0);
      }
    }
    else
    {
      vtkErrorMacro(<< "the input is a " << obj->GetClassName()
                    << ", not a point set: SPH Neighbors needs particles (vtkPolyData, "
                    << "vtkUnstructuredGrid, ...); convert tables with Table To Points");
      return fail(0);
    }
  }
  if (!(nInputs == 1 && vtkPointSet::SafeDownCast(input)))
  {
    AppendLeaves(leaves, points, pointData);
  }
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
  // 2. Positions in place when float or double (vtkPoints are packed xyz).
  vtkSmartPointer<vtkDoubleArray> converted;
  auto positionsOf = [&converted](vtkPoints* pts) {
    sphnb_positions p;
    p.count = static_cast<size_t>(pts->GetNumberOfPoints());
    p.stride = 0;
    vtkDataArray* coords = pts->GetData();
    if (auto* f = vtkAOSDataArrayTemplate<float>::FastDownCast(coords))
    {
      p.data = f->GetPointer(0);
      p.type = SPHNB_FLOAT32;
    }
    else if (auto* d = vtkAOSDataArrayTemplate<double>::FastDownCast(coords))
    {
      p.data = d->GetPointer(0);
      p.type = SPHNB_FLOAT64;
    }
    else
    {
      converted = vtkSmartPointer<vtkDoubleArray>::New();
      converted->SetNumberOfComponents(3);
      converted->SetNumberOfTuples(pts->GetNumberOfPoints());
      for (vtkIdType i = 0; i < pts->GetNumberOfPoints(); ++i)
      {
        converted->SetTuple(i, coords->GetTuple3(i));
      }
      p.data = converted->GetPointer(0);
      p.type = SPHNB_FLOAT64;
    }
    return p;
  };
  sphnb_positions pos = positionsOf(points);

  // 3. The radius.
  double radius = this->Radius;
  std::string source = "Radius property";
  // 3b. Per-particle kernel radii instead of one radius.
  const bool perParticle = this->NeighborDefinition != DEFINITION_FIXED_RADIUS;
  std::vector<double> smoothing;
  if (perParticle)
  {
    // The halo's reach is the largest R of all ranks (every rank takes part,
    // with or without points); the h of each searched particle is read after
    // the exchange (step 5), which brings the halo's h along.
    vtkDataArray* h = n > 0 ? this->FindSmoothingLength(pointData) : nullptr;
    if (n > 0 && (!h || h->GetNumberOfTuples() != n))
    {
      vtkErrorMacro(<< "NeighborDefinition " << this->NeighborDefinition
                    << " needs a smoothing-length point array (SmoothingLengthArray, or one "
                       "named h, hsml, SmoothingLength, ...); none was found");
      return fail(0);
    }
    if (!agreed())
    {
      return 0;
    }
    double range[2] = { 0.0, 0.0 };
    if (h)
    {
      h->GetFiniteRange(range, 0);
    }
    const double largest = halo ? halo->Max(range[1]) : range[1];
    radius = largest > 0.0 ? this->SupportFactor * largest : 1.0;
    std::ostringstream s;
    s << "per particle: SupportFactor " << this->SupportFactor << " x "
      << (h ? h->GetName() : "h") << " (largest " << radius << ")";
    source = s.str();
  }
  else if (!(radius > 0.0))
  {
    if ((halo ? halo->Sum(n) : n) == 0)
    {
      radius = 1.0;
      source = "1 (no points)";
    }
    else if (!this->ChooseRadius(pos, points, pointData, halo.get(), radius, source))
    {
      return fail(0);
    }
  }

  // 2b. Point sets, the activation table and the mask.
  SetPlan plan;
  {
    std::string error;
    if (!PlanSets(this->PointSets, this->SetIdArray, this->ActivePairs ? this->ActivePairs : "",
          this->MaskArray, leaves, pointData, n, plan, error))
    {
      vtkErrorMacro(<< error);
      return fail(0);
    }
    if (!agreed())
    {
      return 0;
    }
    if (halo && !AgreeOnSets(*halo, this->PointSets, this->ActivePairs ? this->ActivePairs : "",
                  plan, error))
    {
      vtkErrorMacro(<< error); // the same on every rank
      return fail(0);
    }
  }
  // In parallel: the halo, with each particle's set and mask as bytes.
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
    halo->Exchange(points, ownData, radius);
    haloSeconds = std::chrono::duration<double>(Clock::now() - tHalo).count();
    pos = positionsOf(halo->Points());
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
  const bool everyCombination =
    std::all_of(plan.Active.begin(), plan.Active.end(), [](uint8_t a) { return a != 0; });
  // Every combination and no mask: one plain search (any backend) gives the
  // same answer as the sets would.
  const bool plain = n == 0 || (everyCombination && plan.Mask.empty());
  // Otherwise the library searches the particles labelled by set, in the
  // output's order, and gives the results in that order.
  std::vector<uint8_t> setOf;
  if (!plain && S > 1)
  {
    setOf.assign(plan.Of.begin(), plan.Of.end());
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
  // Lines need no particular order: the search skips sorting them. With
  // per-particle radii they come with the directions each pair holds.
  const unsigned what = static_cast<unsigned>(SPHNB_COUNTS) |
    (this->GenerateLines ? static_cast<unsigned>(SPHNB_PAIRS | SPHNB_ANY_ORDER) : 0u) |
    (this->GenerateLines && perParticle ? static_cast<unsigned>(SPHNB_PAIR_FLAGS) : 0u);
  sphnb_set_strict(in.Context, this->StrictInequality ? 1 : 0);
  if (perParticle && pos.count > 0)
  {
    vtkDataArray* h = this->FindSmoothingLength(halo ? halo->PointData() : pointData.Get());
    const vtkIdType searched = static_cast<vtkIdType>(pos.count);
    if (h && h->GetNumberOfTuples() == searched)
    {
      smoothing.resize(pos.count);
      for (vtkIdType i = 0; i < searched; ++i)
      {
        smoothing[static_cast<size_t>(i)] = h->GetComponent(i, 0);
      }
    }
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

  const uint32_t* countsPtr = res->counts;
  const uint32_t* pairsPtr = res->pairs;

  const Clock::time_point tSearched = Clock::now();
  // 5. The output.
  const vtkIdType npairs = static_cast<vtkIdType>(res->pair_count);
  vtkIdType drawn = npairs; // lines not flagged ghost
  vtkSmartPointer<vtkCellArray> lines;
  Clock::time_point tCounts, tVertices;
  if (halo)
  {
    // Own points, then the halo points the lines use; ghost flags
    // (vtkSPHNeighborsHalo.h). Cells and arrays are its own.
    halo->ExchangeCounts(countsPtr);
    tCounts = tVertices = Clock::now();
    if (!halo->BuildOutput(output, countsPtr, pairsPtr, npairs, this->GenerateVertices != 0,
          this->GenerateLines != 0, plan.Of, drawn, this))
    {
      sphnb_reset(in.Context); // aborted
      output->Initialize();
      return 1;
    }
    output->GetPointData()->RemoveArray("vtkSPHNeighborsSet");
    output->GetPointData()->RemoveArray("vtkSPHNeighborsMask");
    // Which kernels hold each drawn line's pair: the lines are the pairs
    // with an own first end, in order (vertex cells first).
    if (res->pair_flags && this->GenerateLines)
    {
      vtkNew<vtkUnsignedCharArray> direction;
      direction->SetName("NeighborDirection");
      const vtkIdType verts = output->GetNumberOfVerts();
      direction->SetNumberOfTuples(verts + output->GetNumberOfLines());
      unsigned char* d = direction->GetPointer(0);
      std::fill(d, d + verts, static_cast<unsigned char>(0));
      vtkIdType at = verts;
      for (vtkIdType k = 0; k < npairs && at < direction->GetNumberOfTuples(); ++k)
      {
        if (pairsPtr[2 * k] < static_cast<uint32_t>(n))
        {
          d[at++] = res->pair_flags[k];
        }
      }
      output->GetCellData()->AddArray(direction);
    }
  }
  else
  {
    vtkSmartPointer<vtkDataArray> counts;
    if (res->max_count <= static_cast<uint32_t>(VTK_INT_MAX))
    {
      counts = MakeCounts<vtkIntArray>(countsPtr, n, this->NumberOfThreads);
    }
    else
    {
      counts = MakeCounts<vtkIdTypeArray>(countsPtr, n, this->NumberOfThreads);
    }
    output->GetPointData()->AddArray(counts);
    output->GetPointData()->SetActiveScalars("NeighborCount");

    // 32-bit cell arrays when every offset fits: half the memory and time.
    const bool small = n < VTK_TYPE_INT32_MAX && 2 * npairs < VTK_TYPE_INT32_MAX;
    tCounts = Clock::now();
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
    tVertices = Clock::now();
    // Zero copy: with 32-bit storage the pair list (i, j), i < j, is the line
    // connectivity bit for bit. The filter takes the pair block from the
    // context (sphnb_take_output) and the connectivity array adopts it, freeing
    // it with free(); otherwise the pairs are copied.
    vtkSmartPointer<vtkDataArray> lineOffsets;
    if (this->GenerateLines)
    {
      lines = vtkSmartPointer<vtkCellArray>::New();
      if (small)
      {
        vtkSmartPointer<vtkTypeInt32Array> offsets =
          LineOffsets<vtkTypeInt32Array>(this, npairs, this->NumberOfThreads);
        lineOffsets = offsets;
        void* data = nullptr;
        void* block = nullptr;
        if (offsets && npairs > 0 &&
          sphnb_take_output(in.Context, SPHNB_OUTPUT_PAIRS, &data, &block) == SPHNB_OK)
        {
          lines->SetData(offsets, AdoptPairs(data, block, npairs));
        }
        else if (offsets)
        {
          vtkSmartPointer<vtkTypeInt32Array> conn =
            LineConnectivity<vtkTypeInt32Array>(this, pairsPtr, npairs, this->NumberOfThreads);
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
          ? LineConnectivity<vtkTypeInt64Array>(this, pairsPtr, npairs, this->NumberOfThreads)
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
  }
  // Which kernels hold each line's pair, as cell data (vertex cells first).
  if (lines && res->pair_flags)
  {
    vtkNew<vtkUnsignedCharArray> direction;
    direction->SetName("NeighborDirection");
    const vtkIdType verts = this->GenerateVertices ? n : 0;
    direction->SetNumberOfTuples(verts + npairs);
    unsigned char* d = direction->GetPointer(0);
    std::fill(d, d + verts, static_cast<unsigned char>(0));
    std::copy(res->pair_flags, res->pair_flags + npairs, d + verts);
    output->GetCellData()->AddArray(direction);
  }
  const Clock::time_point tLines = Clock::now();
  this->UsedRadius = radius;
  this->UsedRadiusSource = source;
  this->UsedBackend = sphnb_backend_name(res->backend);
  this->SearchSeconds = res->seconds;
  this->PairCount = drawn;
  const std::string reason = res->backend_reason ? res->backend_reason : "";
  sphnb_reset(in.Context);
  res = nullptr;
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
  pc->SetValue(0, drawn);
  fd->AddArray(pc);
  if (halo)
  {
    // This rank's share of the parallel search.
    const vtkIdType figures[] = { halo->Rank(), halo->Size(), halo->PartnerCount(),
      halo->SentCount(), halo->HaloCount(), halo->GhostPointsUsed(), halo->GhostLines() };
    const char* const figureNames[] = { "rank", "ranks", "partners", "sent", "received",
      "ghost points", "ghost lines" };
    vtkNew<vtkIdTypeArray> share;
    share->SetName("SPHNeighborsHalo");
    share->SetNumberOfComponents(7);
    share->SetNumberOfTuples(1);
    for (int c = 0; c < 7; ++c)
    {
      share->SetComponentName(c, figureNames[c]);
      share->SetTypedComponent(0, c, figures[c]);
    }
    fd->AddArray(share);
    AddDouble(fd, "SPHNeighborsHaloSeconds", haloSeconds); // the exchange of step 5
    vtkLogF(INFO,
      "SPH Neighbors rank %d of %d: %lld own particles, %lld sent to %d partners, %lld "
      "received, %lld ghost points and %lld ghost lines in the output, %lld lines drawn",
      halo->Rank(), halo->Size(), static_cast<long long>(n),
      static_cast<long long>(halo->SentCount()), halo->PartnerCount(),
      static_cast<long long>(halo->HaloCount()), static_cast<long long>(halo->GhostPointsUsed()),
      static_cast<long long>(halo->GhostLines()), static_cast<long long>(drawn));
  }

  // The point sets: PointSet, field data and a summary in the output window.
  this->UsedSetIds = plan.Ids;
  this->UsedActivePairs.clear();
  for (size_t q = 0; q < S; ++q)
  {
    for (size_t c = 0; c < S; ++c)
    {
      if (plan.Active[q * S + c])
      {
        this->UsedActivePairs.push_back(plan.Ids[q]);
        this->UsedActivePairs.push_back(plan.Ids[c]);
      }
    }
  }
  if (this->PointSets != POINT_SETS_ALL || !plan.Mask.empty() || !everyCombination)
  {
    if (!plan.Of.empty())
    {
      vtkNew<vtkIntArray> setArray;
      setArray->SetName("PointSet");
      const vtkIdType nOut = output->GetNumberOfPoints(); // in parallel, ghosts too
      setArray->SetNumberOfValues(nOut);
      for (vtkIdType i = 0; i < nOut; ++i)
      {
        setArray->SetValue(i, plan.Ids[static_cast<size_t>(plan.Of[static_cast<size_t>(i)])]);
      }
      output->GetPointData()->AddArray(setArray);
    }
    vtkNew<vtkIntArray> ids;
    ids->SetName("SPHNeighborsSetIds");
    vtkNew<vtkStringArray> names;
    names->SetName("SPHNeighborsSetNames");
    vtkNew<vtkStringArray> boundary;
    boundary->SetName("SPHNeighborsSetBoundary");
    for (size_t k = 0; k < S; ++k)
    {
      ids->InsertNextValue(plan.Ids[k]);
      names->InsertNextValue(plan.Names[k]);
      boundary->InsertNextValue(plan.Boundary[k]);
    }
    fd->AddArray(ids);
    fd->AddArray(names);
    fd->AddArray(boundary);
    vtkNew<vtkIntArray> active;
    active->SetName("SPHNeighborsActivePairs");
    active->SetNumberOfComponents(2);
    active->SetComponentName(0, "query");
    active->SetComponentName(1, "candidate");
    active->SetNumberOfTuples(static_cast<vtkIdType>(this->UsedActivePairs.size() / 2));
    for (size_t k = 0; k < this->UsedActivePairs.size(); ++k)
    {
      active->SetValue(static_cast<vtkIdType>(k), this->UsedActivePairs[k]);
    }
    fd->AddArray(active);
    const std::string summary = DescribePlan(plan, this->MaskArray);
    AddString(fd, "SPHNeighborsActivePairsSource", plan.ActiveSource);
    AddString(fd, "SPHNeighborsPointSetsSummary", summary);
    // In parallel every rank has the same list: rank 0 reports it.
    const bool report = !halo || halo->Rank() == 0;
    if (report && (plan.AutoOff || !plan.Notes.empty()))
    {
      // A choice made for the user, or ids that match nothing: a warning, as
      // for the automatic radius ("All" searches every combination).
      vtkWarningMacro(<< plan.Notes << summary
                      << (plan.AutoOff ? "; set ActivePairs to All to search every combination"
                                       : ""));
    }
    else if (report)
    {
      vtkOutputWindowDisplayText((summary + "\n").c_str());
    }
  }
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
  os << indent << "UsedRadius: " << this->UsedRadius << "\n";
  os << indent << "UsedRadiusSource: " << this->UsedRadiusSource << "\n";
  os << indent << "UsedBackend: " << this->UsedBackend << "\n";
  os << indent << "SearchSeconds: " << this->SearchSeconds << "\n";
  os << indent << "FilterSeconds: " << this->FilterSeconds << "\n";
  os << indent << "PairCount: " << this->PairCount << "\n";
  os << indent << "UsedSetIds:";
  for (int id : this->UsedSetIds)
  {
    os << " " << id;
  }
  os << "\n" << indent << "UsedActivePairs:";
  for (size_t k = 0; k + 1 < this->UsedActivePairs.size(); k += 2)
  {
    os << " " << this->UsedActivePairs[k] << "->" << this->UsedActivePairs[k + 1];
  }
  os << "\n";
  os << indent << "Context: " << (this->Internal->Context ? "created" : "none") << "\n";
}
