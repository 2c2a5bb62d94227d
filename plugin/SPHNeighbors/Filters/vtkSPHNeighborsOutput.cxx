// vtkSPHNeighborsOutput: the phases are named at the top of vtkSPHNeighborsOutput.h.
#include "vtkSPHNeighborsOutput.h"

#include "vtkAlgorithm.h"
#include "vtkCellArray.h"
#include "vtkCellData.h"
#include "vtkDoubleArray.h"
#include "vtkFieldData.h"
#include "vtkIdTypeArray.h"
#include "vtkIntArray.h"
#include "vtkLogger.h"
#include "vtkNew.h"
#include "vtkPointData.h"
#include "vtkPoints.h"
#include "vtkPolyData.h"
#include "vtkSMPTools.h"
#include "vtkSPHNeighborsHalo.h"
#include "vtkSmartPointer.h"
#include "vtkStringArray.h"
#include "vtkTypeInt32Array.h"
#include "vtkTypeInt64Array.h"
#include "vtkUnsignedCharArray.h"

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <thread>
#include <unordered_map>

namespace
{
// The output's share of the filter's progress starts here (the search ends).
constexpr double OutputBegin = 0.8;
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

// Runs fn(begin, end) over [0, n) in chunks through vtkSMPTools::For (at
// most `threads` threads when > 0; vtkSMPTools' own setting otherwise). Only
// the thread that called it reports progress (from p0 to p1) and checks
// abort, once per chunk; the others stop at their next chunk. Returns false
// when aborted.
template <typename Fn>
bool For(vtkAlgorithm* self, vtkIdType n, int threads, double p0, double p1, Fn fn)
{
  if (n <= 0)
  {
    return true;
  }
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<bool> stop(false);
  std::atomic<vtkIdType> done(0);
  auto body = [&](vtkIdType b, vtkIdType e) {
    const bool reports = self && std::this_thread::get_id() == caller;
    for (vtkIdType first = b; first < e; first += Chunk)
    {
      if (stop.load(std::memory_order_relaxed))
      {
        return;
      }
      const vtkIdType last = std::min(first + Chunk, e);
      fn(first, last);
      const vtkIdType all = done.fetch_add(last - first) + (last - first);
      if (reports)
      {
        if (self->CheckAbort())
        {
          stop.store(true);
          return;
        }
        self->UpdateProgress(p0 + (p1 - p0) * static_cast<double>(all) / n);
      }
    }
  };
  if (threads > 0)
  {
    vtkSMPTools::LocalScope(
      vtkSMPTools::Config{ threads }, [&]() { vtkSMPTools::For(0, n, Chunk, body); });
  }
  else
  {
    vtkSMPTools::For(0, n, Chunk, body);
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
  For(nullptr, n, threads, 0.0, 0.0, [&](vtkIdType b, vtkIdType e) {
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
  For(nullptr, n, threads, 0.0, 0.0, [&](vtkIdType b, vtkIdType e) {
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
vtkSmartPointer<ArrayT> LineOffsets(vtkAlgorithm* self, vtkIdType npairs, int threads)
{
  using ValueT = typename ArrayT::ValueType;
  auto offsets = vtkSmartPointer<ArrayT>::New();
  offsets->SetNumberOfValues(npairs + 1);
  ValueT* o = offsets->GetPointer(0);
  const bool done = For(self, npairs + 1, threads, OutputBegin + 0.02, 0.9,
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
  vtkAlgorithm* self, const uint32_t* pairs, vtkIdType npairs, int threads)
{
  using ValueT = typename ArrayT::ValueType;
  auto conn = vtkSmartPointer<ArrayT>::New();
  conn->SetNumberOfValues(2 * npairs);
  ValueT* c = conn->GetPointer(0);
  const bool done =
    For(self, npairs, threads, 0.9, 0.98, [&](vtkIdType b, vtkIdType e) {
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
} // namespace

//------------------------------------------------------------------------------
// 1-4 on one rank.
void vtkSPHNeighborsOutput::AddImages(
  vtkPolyData* output, const uint8_t* images, const double box[6], unsigned axes)
{
  const vtkIdType n = output->GetNumberOfPoints(); // the images go after these
  vtkCellArray* lines = output->GetLines();
  if (!lines || lines->GetNumberOfCells() == 0)
  {
    return;
  }
  vtkDataArray* conn = lines->GetConnectivityArray();
  const vtkIdType nlines = lines->GetNumberOfCells();
  const unsigned none = 0x15u; // k = 0 on every axis
  // One image point per (particle, shift), in the order lines first need it.
  std::map<std::pair<vtkIdType, unsigned>, vtkIdType> made;
  std::vector<vtkIdType> source;
  std::vector<unsigned> shift;
  for (vtkIdType k = 0; k < nlines; ++k)
  {
    if (images[k] == none)
    {
      continue;
    }
    const vtkIdType j = static_cast<vtkIdType>(conn->GetComponent(2 * k + 1, 0));
    auto key = std::make_pair(j, static_cast<unsigned>(images[k]));
    auto found = made.find(key);
    vtkIdType at;
    if (found == made.end())
    {
      at = n + static_cast<vtkIdType>(source.size());
      made.emplace(key, at);
      source.push_back(j);
      shift.push_back(images[k]);
    }
    else
    {
      at = found->second;
    }
    conn->SetComponent(2 * k + 1, 0, static_cast<double>(at));
  }
  const vtkIdType m = static_cast<vtkIdType>(source.size());
  // Points: a copy (the input's may be shared), then the images.
  vtkNew<vtkPoints> points;
  points->SetDataType(output->GetPoints()->GetDataType());
  points->SetNumberOfPoints(n + m);
  if (n > 0)
  {
    points->GetData()->InsertTuples(0, n, 0, output->GetPoints()->GetData());
  }
  for (vtkIdType q = 0; q < m; ++q)
  {
    double p[3];
    output->GetPoints()->GetPoint(source[static_cast<size_t>(q)], p);
    for (int a = 0; a < 3; ++a)
    {
      const int k = SPHNB_PAIR_IMAGE_K(shift[static_cast<size_t>(q)], a);
      if ((axes >> a & 1u) && k != 0)
      {
        p[a] -= k * (box[2 * a + 1] - box[2 * a]); // x_j - k L: next to i
      }
    }
    points->SetPoint(n + q, p);
  }
  // Point data: every array extended by the images' originals.
  vtkPointData* pd = output->GetPointData();
  vtkNew<vtkPointData> extended;
  extended->CopyAllOn();
  extended->CopyAllocate(pd, n + m);
  for (vtkIdType i = 0; i < n; ++i)
  {
    extended->CopyData(pd, i, i);
  }
  for (vtkIdType q = 0; q < m; ++q)
  {
    extended->CopyData(pd, source[static_cast<size_t>(q)], n + q);
  }
  vtkDataArray* before = pd->GetArray(vtkDataSetAttributes::GhostArrayName()); // halo points
  vtkNew<vtkUnsignedCharArray> ghost;
  ghost->SetName(vtkDataSetAttributes::GhostArrayName());
  ghost->SetNumberOfTuples(n + m);
  vtkNew<vtkIdTypeArray> imageOf;
  imageOf->SetName("ImageOf");
  imageOf->SetNumberOfTuples(n + m);
  for (vtkIdType i = 0; i < n + m; ++i)
  {
    ghost->SetValue(i,
      i < n ? (before ? static_cast<unsigned char>(before->GetComponent(i, 0)) : 0)
            : static_cast<unsigned char>(vtkDataSetAttributes::DUPLICATEPOINT));
    imageOf->SetValue(i, i < n ? i : source[static_cast<size_t>(i - n)]);
  }
  extended->AddArray(ghost);
  extended->AddArray(imageOf);
  extended->SetActiveScalars("NeighborCount");
  output->SetPoints(points);
  pd->ShallowCopy(extended);
}

//------------------------------------------------------------------------------
bool vtkSPHNeighborsOutput::Build(vtkAlgorithm* self, sphnb_context* ctx,
  const sphnb_result* res, vtkIdType n, bool generateVertices, bool generateLines, int threads,
  vtkPolyData* output, Stamps& stamps)
{
  const vtkIdType npairs = static_cast<vtkIdType>(res->pair_count);
  const uint32_t* pairsPtr = res->pairs;
  // 1. NeighborCount.
  vtkSmartPointer<vtkDataArray> counts;
  if (res->max_count <= static_cast<uint32_t>(VTK_INT_MAX))
  {
    counts = MakeCounts<vtkIntArray>(res->counts, n, threads);
  }
  else
  {
    counts = MakeCounts<vtkIdTypeArray>(res->counts, n, threads);
  }
  output->GetPointData()->AddArray(counts);
  output->GetPointData()->SetActiveScalars("NeighborCount");

  // 32-bit cell arrays when every offset fits: half the memory and time.
  const bool small = n < VTK_TYPE_INT32_MAX && 2 * npairs < VTK_TYPE_INT32_MAX;
  stamps.Counts = Clock::now();
  // 2. Vertices.
  if (generateVertices)
  {
    vtkNew<vtkCellArray> verts;
    if (small)
    {
      FillVertices<vtkTypeInt32Array>(n, verts, threads);
    }
    else
    {
      FillVertices<vtkTypeInt64Array>(n, verts, threads);
    }
    output->SetVerts(verts);
  }
  stamps.Vertices = Clock::now();
  if (!generateLines)
  {
    return true;
  }
  // 3. Lines. Zero copy: with 32-bit storage the pair list (i, j), i < j, is
  // the line connectivity bit for bit. The pair block is taken from the
  // context (sphnb_take_output) and the connectivity array adopts it,
  // freeing it with free(); otherwise the pairs are copied.
  vtkNew<vtkCellArray> lines;
  vtkSmartPointer<vtkDataArray> lineOffsets;
  if (small)
  {
    vtkSmartPointer<vtkTypeInt32Array> offsets =
      LineOffsets<vtkTypeInt32Array>(self, npairs, threads);
    lineOffsets = offsets;
    void* data = nullptr;
    void* block = nullptr;
    if (offsets && npairs > 0 &&
      sphnb_take_output(ctx, SPHNB_OUTPUT_PAIRS, &data, &block) == SPHNB_OK)
    {
      lines->SetData(offsets, AdoptPairs(data, block, npairs));
    }
    else if (offsets)
    {
      vtkSmartPointer<vtkTypeInt32Array> conn =
        LineConnectivity<vtkTypeInt32Array>(self, pairsPtr, npairs, threads);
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
      LineOffsets<vtkTypeInt64Array>(self, npairs, threads);
    vtkSmartPointer<vtkTypeInt64Array> conn =
      offsets ? LineConnectivity<vtkTypeInt64Array>(self, pairsPtr, npairs, threads) : nullptr;
    if (conn)
    {
      lineOffsets = offsets;
      lines->SetData(offsets, conn);
    }
  }
  if (!lineOffsets)
  {
    return false; // aborted
  }
  // 4. Which kernels hold each line's pair, as cell data (vertex cells first).
  if (res->pair_flags)
  {
    vtkNew<vtkUnsignedCharArray> direction;
    direction->SetName("NeighborDirection");
    const vtkIdType verts = generateVertices ? n : 0;
    direction->SetNumberOfTuples(verts + npairs);
    unsigned char* d = direction->GetPointer(0);
    std::fill(d, d + verts, static_cast<unsigned char>(0));
    std::copy(res->pair_flags, res->pair_flags + npairs, d + verts);
    output->GetCellData()->AddArray(direction);
  }
  output->SetLines(lines);
  return true;
}

//------------------------------------------------------------------------------
// 1-4 in parallel.
bool vtkSPHNeighborsOutput::BuildParallel(vtkAlgorithm* self, vtkSPHNeighborsHalo& halo,
  const sphnb_result* res, vtkIdType n, bool generateVertices, bool generateLines,
  std::vector<int>& setOf, vtkPolyData* output, vtkIdType& drawn, Stamps& stamps)
{
  const vtkIdType npairs = static_cast<vtkIdType>(res->pair_count);
  const uint32_t* pairsPtr = res->pairs;
  // Own points, then the halo points the lines use; ghost flags
  // (vtkSPHNeighborsHalo.h). Cells and arrays are its own.
  halo.ExchangeCounts(res->counts);
  stamps.Counts = stamps.Vertices = Clock::now();
  if (!halo.BuildOutput(output, res->counts, pairsPtr, npairs, generateVertices, generateLines,
        setOf, drawn, self))
  {
    return false; // aborted
  }
  output->GetPointData()->RemoveArray("vtkSPHNeighborsSet");
  output->GetPointData()->RemoveArray("vtkSPHNeighborsMask");
  // 4. Which kernels hold each drawn line's pair (vertex cells first).
  if (res->pair_flags && generateLines)
  {
    const std::vector<uint8_t> flags = DrawnLineBytes(res, res->pair_flags, n);
    vtkNew<vtkUnsignedCharArray> direction;
    direction->SetName("NeighborDirection");
    const vtkIdType verts = output->GetNumberOfVerts();
    const vtkIdType lines = std::min(output->GetNumberOfLines(), static_cast<vtkIdType>(flags.size()));
    direction->SetNumberOfTuples(verts + output->GetNumberOfLines());
    unsigned char* d = direction->GetPointer(0);
    std::fill(d, d + verts + output->GetNumberOfLines(), static_cast<unsigned char>(0));
    std::copy(flags.begin(), flags.begin() + lines, d + verts);
    output->GetCellData()->AddArray(direction);
  }
  return true;
}

//------------------------------------------------------------------------------
std::vector<uint8_t> vtkSPHNeighborsOutput::DrawnLineBytes(
  const sphnb_result* res, const uint8_t* perPair, vtkIdType n)
{
  std::vector<uint8_t> bytes;
  for (uint64_t k = 0; k < res->pair_count; ++k)
  {
    if (res->pairs[2 * k] < static_cast<uint32_t>(n))
    {
      bytes.push_back(perPair[k]);
    }
  }
  return bytes;
}

//------------------------------------------------------------------------------
// 5. Figures.
void vtkSPHNeighborsOutput::AddFigures(vtkFieldData* fd, const Figures& f)
{
  AddDouble(fd, "SPHNeighborsRadius", f.Radius);
  AddString(fd, "SPHNeighborsRadiusSource", f.RadiusSource);
  AddString(fd, "SPHNeighborsBackend", f.Backend);
  AddString(fd, "SPHNeighborsBackendReason", f.BackendReason);
  AddDouble(fd, "SPHNeighborsSearchSeconds", f.SearchSeconds);
  AddDouble(fd, "SPHNeighborsFilterSeconds", f.FilterSeconds);
  // Where the filter's own time goes (bench/plugin_overhead.py reads it).
  vtkNew<vtkDoubleArray> phases;
  phases->SetName("SPHNeighborsFilterPhaseSeconds");
  const char* const phaseNames[] = { "gather", "radius", "search call", "NeighborCount",
    "vertices", "lines", "release" };
  phases->SetNumberOfComponents(7);
  phases->SetNumberOfTuples(1);
  for (int c = 0; c < 7; ++c)
  {
    phases->SetComponentName(c, phaseNames[c]);
    phases->SetComponent(
      0, c, std::chrono::duration<double>(f.Phases[c + 1] - f.Phases[c]).count());
  }
  fd->AddArray(phases);
  vtkNew<vtkIdTypeArray> pc;
  pc->SetName("SPHNeighborsPairCount");
  pc->SetNumberOfTuples(1);
  pc->SetValue(0, f.Drawn);
  fd->AddArray(pc);
}

void vtkSPHNeighborsOutput::AddHaloFigures(
  vtkFieldData* fd, vtkSPHNeighborsHalo& halo, double haloSeconds, vtkIdType n, vtkIdType drawn)
{
  // This rank's share of the parallel search.
  const vtkIdType figures[] = { halo.Rank(), halo.Size(), halo.PartnerCount(), halo.SentCount(),
    halo.HaloCount(), halo.GhostPointsUsed(), halo.GhostLines() };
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
  AddDouble(fd, "SPHNeighborsHaloSeconds", haloSeconds); // the exchange
  vtkLogF(INFO,
    "SPH Neighbors rank %d of %d: %lld own particles, %lld sent to %d partners, %lld "
    "received, %lld ghost points and %lld ghost lines in the output, %lld lines drawn",
    halo.Rank(), halo.Size(), static_cast<long long>(n), static_cast<long long>(halo.SentCount()),
    halo.PartnerCount(), static_cast<long long>(halo.HaloCount()),
    static_cast<long long>(halo.GhostPointsUsed()), static_cast<long long>(halo.GhostLines()),
    static_cast<long long>(drawn));
}
