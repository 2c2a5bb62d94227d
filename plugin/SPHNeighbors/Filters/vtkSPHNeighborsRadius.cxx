// vtkSPHNeighborsRadius: the phases are named at the top of vtkSPHNeighborsRadius.h.
#include "vtkSPHNeighborsRadius.h"

#include "vtkAOSDataArrayTemplate.h"
#include "vtkDataArray.h"
#include "vtkDataSetAttributes.h"
#include "vtkDoubleArray.h"
#include "vtkLogger.h"
#include "vtkNew.h"
#include "vtkPointData.h"
#include "vtkPoints.h"
#include "vtkSPHNeighbors.h"
#include "vtkSPHNeighborsHalo.h"
#include "vtkSPHNeighborsInput.h"
#include "vtkSmartPointer.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <unordered_map>

namespace
{
// Names SPH codes give their smoothing-length array, in order of preference.
const char* const SmoothingLengthNames[] = { "h", "H", "hsml", "Hsml", "HSML", "FLUID_h",
  "SmoothingLength", "smoothing_length", "smoothingLength", "SmoothingLengths",
  "smoothing_lengths", "smoothinglength" };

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
} // namespace

//------------------------------------------------------------------------------
vtkDataArray* vtkSPHNeighborsRadius::FindSmoothingLength(
  vtkSPHNeighbors* self, vtkDataSetAttributes* pointData)
{
  vtkDataArray* h = nullptr;
  if (!vtkSPHNeighborsInput::IsAutoName(self->GetSmoothingLengthArray()))
  {
    h = pointData ? pointData->GetArray(self->GetSmoothingLengthArray()) : nullptr;
    if (!h)
    {
      vtkWarningWithObjectMacro(self,
        << "SmoothingLengthArray '" << self->GetSmoothingLengthArray()
        << "' is not a point array of the input; looking for h, hsml, ...");
    }
    else if (h->GetNumberOfComponents() != 1)
    {
      vtkWarningWithObjectMacro(self,
        << "SmoothingLengthArray '" << self->GetSmoothingLengthArray() << "' has "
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
      const std::string l = vtkSPHNeighborsInput::Lower(a->GetName());
      for (const char* name : SmoothingLengthNames)
      {
        if (l == vtkSPHNeighborsInput::Lower(name))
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
bool vtkSPHNeighborsRadius::Choose(vtkSPHNeighbors* self, const sphnb_positions& pos,
  vtkPoints* points, vtkDataSetAttributes* pointData, vtkSPHNeighborsHalo* halo, double& radius,
  std::string& source)
{
  // In parallel every rank takes part in the same reductions, with or
  // without points, and reaches the same radius; rank 0 reports it.
  const bool report = !halo || halo->Rank() == 0;
  if (halo && pos.count == 0)
  {
    pointData = nullptr; // no h and no spacing to contribute
  }
  // 1. A smoothing-length array: the named one, else the usual names.
  vtkDataArray* h = FindSmoothingLength(self, pointData);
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
      radius = self->GetSupportFactor() * range[1];
      std::ostringstream s;
      s << "SupportFactor " << self->GetSupportFactor() << " x max(" << hName
        << ") = " << self->GetSupportFactor() << " x " << range[1];
      if (range[0] < range[1])
      {
        s << " (h varies from " << range[0] << "; the largest is used)";
      }
      source = s.str();
      if (report)
      {
        vtkLog(INFO, "SPH Neighbors, Radius 0: chose radius " << radius << " = " << source);
      }
      return true;
    }
    if (report)
    {
      vtkWarningWithObjectMacro(self,
        << "smoothing-length array '" << hName
        << "' has no positive finite value; estimating the particle spacing");
    }
  }

  // 2. Twice the typical particle spacing.
  const vtkIdType n = static_cast<vtkIdType>(pos.count);
  bool finite = pos.type == SPHNB_FLOAT32
    ? AllFinite(static_cast<const float*>(pos.data), n)
    : AllFinite(static_cast<const double*>(pos.data), n);
  vtkIdType samples = std::min<vtkIdType>(n, self->GetSpacingSampleSize());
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
        self->GetSpacingSampleSize(), samples);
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
      vtkLog(INFO,
        "SPH Neighbors, Radius 0: chose radius 1 (fewer than 2 points"
          << (halo ? " on every rank" : "") << ")");
    }
    return true;
  }
  if (!(spacing > 0.0) || !std::isfinite(spacing))
  {
    vtkErrorWithObjectMacro(self,
      << "Radius 0 and every sampled particle coincides with another: "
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
    vtkLog(INFO, "SPH Neighbors, Radius 0: chose radius " << radius << " = " << source);
  }
  return true;
}

//------------------------------------------------------------------------------
// 4. Per-particle kernel radii.
bool vtkSPHNeighborsRadius::KernelArray(
  vtkSPHNeighbors* self, vtkDataSetAttributes* pd, vtkIdType n, vtkDataArray*& h)
{
  h = n > 0 ? FindSmoothingLength(self, pd) : nullptr;
  if (n > 0 && (!h || h->GetNumberOfTuples() != n))
  {
    vtkErrorWithObjectMacro(self,
      << "NeighborDefinition " << self->GetNeighborDefinition()
      << " needs a smoothing-length point array (SmoothingLengthArray, or one "
         "named h, hsml, SmoothingLength, ...); none was found");
    return false;
  }
  return true;
}

void vtkSPHNeighborsRadius::LargestKernel(vtkSPHNeighbors* self, vtkDataArray* h,
  vtkSPHNeighborsHalo* halo, double& radius, std::string& source)
{
  // The halo's reach is the largest R of all ranks (every rank takes part,
  // with or without points); the h of each searched particle is read after
  // the exchange (SmoothingLengths), which brings the halo's h along.
  double range[2] = { 0.0, 0.0 };
  if (h)
  {
    h->GetFiniteRange(range, 0);
  }
  const double largest = halo ? halo->Max(range[1]) : range[1];
  radius = largest > 0.0 ? self->GetSupportFactor() * largest : 1.0;
  std::ostringstream s;
  s << "per particle: SupportFactor " << self->GetSupportFactor() << " x "
    << (h ? h->GetName() : "h") << " (largest " << radius << ")";
  source = s.str();
}

void vtkSPHNeighborsRadius::SmoothingLengths(
  vtkSPHNeighbors* self, vtkDataSetAttributes* pd, size_t count, std::vector<double>& smoothing)
{
  smoothing.clear();
  if (count == 0)
  {
    return;
  }
  vtkDataArray* h = FindSmoothingLength(self, pd);
  const vtkIdType searched = static_cast<vtkIdType>(count);
  if (h && h->GetNumberOfTuples() == searched)
  {
    smoothing.resize(count);
    for (vtkIdType i = 0; i < searched; ++i)
    {
      smoothing[static_cast<size_t>(i)] = h->GetComponent(i, 0);
    }
  }
}
