// vtkSPHNeighborsHalo: the phases are named at the top of vtkSPHNeighborsHalo.h.
#include "vtkSPHNeighborsHalo.h"

#include "vtkAlgorithm.h"
#include "vtkCellArray.h"
#include "vtkCellData.h"
#include "vtkCommunicator.h"
#include "vtkDataArray.h"
#include "vtkDataSetAttributes.h"
#include "vtkIdList.h"
#include "vtkIdTypeArray.h"
#include "vtkIntArray.h"
#include "vtkMultiProcessController.h"
#include "vtkNew.h"
#include "vtkPointData.h"
#include "vtkPoints.h"
#include "vtkPolyData.h"
#include "vtkUnsignedCharArray.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace
{
// Message tags of the two point-to-point rounds.
constexpr int HaloTag = 51601;
constexpr int CountTag = 51602;
// Pairs classified between two abort checks.
constexpr vtkIdType PairChunk = vtkIdType(1) << 22;
}

//------------------------------------------------------------------------------
vtkSPHNeighborsHalo* vtkSPHNeighborsHalo::For(vtkMultiProcessController* controller)
{
  if (!controller || controller->GetNumberOfProcesses() < 2)
  {
    return nullptr;
  }
  return new vtkSPHNeighborsHalo(controller);
}

vtkSPHNeighborsHalo::vtkSPHNeighborsHalo(vtkMultiProcessController* c)
  : Controller(c)
  , Me(c->GetLocalProcessId())
  , Ranks(c->GetNumberOfProcesses())
{
}

vtkSPHNeighborsHalo::~vtkSPHNeighborsHalo() = default;

//------------------------------------------------------------------------------
// 1, 2. Votes and reductions.
bool vtkSPHNeighborsHalo::Agree(bool ok)
{
  int mine = ok ? 1 : 0, all = 0;
  this->Controller->AllReduce(&mine, &all, 1, vtkCommunicator::MIN_OP);
  return all == 1;
}

double vtkSPHNeighborsHalo::Max(double v)
{
  double r = v;
  this->Controller->AllReduce(&v, &r, 1, vtkCommunicator::MAX_OP);
  return r;
}

double vtkSPHNeighborsHalo::Min(double v)
{
  double r = v;
  this->Controller->AllReduce(&v, &r, 1, vtkCommunicator::MIN_OP);
  return r;
}

long long vtkSPHNeighborsHalo::Sum(long long v)
{
  long long r = v;
  this->Controller->AllReduce(&v, &r, 1, vtkCommunicator::SUM_OP);
  return r;
}

namespace
{
// Every rank's `n` values, in rank order; `offsets` gets where each begins.
template <typename T>
std::vector<T> GatherV(vtkMultiProcessController* controller, const T* data, vtkIdType n,
  std::vector<vtkIdType>& offsets)
{
  const long long mine = static_cast<long long>(n);
  std::vector<long long> sizes(static_cast<size_t>(controller->GetNumberOfProcesses()));
  controller->AllGather(&mine, sizes.data(), 1);
  std::vector<vtkIdType> lengths(sizes.begin(), sizes.end());
  offsets.assign(sizes.size() + 1, 0);
  for (size_t r = 0; r < sizes.size(); ++r)
  {
    offsets[r + 1] = offsets[r] + lengths[r];
  }
  std::vector<T> all(static_cast<size_t>(offsets.back()) + 1); // + 1: never empty
  const T none = T();
  controller->AllGatherV(n > 0 ? data : &none, all.data(), n, lengths.data(), offsets.data());
  all.pop_back();
  return all;
}
}

std::vector<std::string> vtkSPHNeighborsHalo::GatherText(const std::string& text)
{
  std::vector<vtkIdType> offsets;
  const std::vector<char> all = GatherV(
    this->Controller, text.data(), static_cast<vtkIdType>(text.size()), offsets);
  std::vector<std::string> out;
  for (size_t r = 0; r + 1 < offsets.size(); ++r)
  {
    out.emplace_back(all.data() + offsets[r], static_cast<size_t>(offsets[r + 1] - offsets[r]));
  }
  return out;
}

std::vector<double> vtkSPHNeighborsHalo::GatherValues(const std::vector<double>& values)
{
  std::vector<vtkIdType> offsets;
  return GatherV(this->Controller, values.data(), static_cast<vtkIdType>(values.size()), offsets);
}

//------------------------------------------------------------------------------
bool vtkSPHNeighborsHalo::HasGhostPoints(vtkDataSetAttributes* pd)
{
  vtkDataArray* ghosts = pd ? pd->GetArray(vtkDataSetAttributes::GhostArrayName()) : nullptr;
  for (vtkIdType i = 0; ghosts && i < ghosts->GetNumberOfTuples(); ++i)
  {
    if (static_cast<int>(ghosts->GetComponent(i, 0)) & vtkDataSetAttributes::DUPLICATEPOINT)
    {
      return true;
    }
  }
  return false;
}

//------------------------------------------------------------------------------
// 3. GlobalIds.
vtkSmartPointer<vtkDataArray> vtkSPHNeighborsHalo::GlobalIds(
  vtkDataSetAttributes* pd, vtkIdType n, bool& generated)
{
  vtkDataArray* ids = pd ? pd->GetGlobalIds() : nullptr;
  const bool usable = ids && ids->GetNumberOfTuples() == n && ids->GetNumberOfComponents() == 1;
  // Generated unless every rank holding points has them.
  generated = this->Max(n > 0 && !usable ? 1.0 : 0.0) > 0.0;
  if (!generated)
  {
    return ids;
  }
  const long long mine = static_cast<long long>(n);
  std::vector<long long> counts(static_cast<size_t>(this->Ranks));
  this->Controller->AllGather(&mine, counts.data(), 1);
  vtkIdType offset = 0;
  for (int r = 0; r < this->Me; ++r)
  {
    offset += static_cast<vtkIdType>(counts[static_cast<size_t>(r)]);
  }
  vtkNew<vtkIdTypeArray> made;
  made->SetName("GlobalPointIds");
  made->SetNumberOfValues(n);
  for (vtkIdType i = 0; i < n; ++i)
  {
    made->SetValue(i, offset + i);
  }
  return vtkSmartPointer<vtkDataArray>(made.GetPointer());
}

//------------------------------------------------------------------------------
template <typename Fn>
void vtkSPHNeighborsHalo::Pairwise(Fn exchange)
{
  // Ascending partners, the lower rank of each pair sending first: the
  // lexicographically smallest unfinished pair can always proceed.
  for (size_t k = 0; k < this->Partners.size(); ++k)
  {
    exchange(k, this->Me < this->Partners[k]);
  }
}

vtkIdType vtkSPHNeighborsHalo::SentCount() const
{
  vtkIdType s = 0;
  for (const auto& ids : this->Sent)
  {
    s += static_cast<vtkIdType>(ids.size());
  }
  return s;
}

//------------------------------------------------------------------------------
// 4, 5. Boxes and the halo exchange.
void vtkSPHNeighborsHalo::Exchange(
  vtkPoints* own, vtkPointData* ownData, double reach, unsigned axes, const double* periodicBox)
{
  // The box length along each periodic axis (0: open).
  double length[3] = { 0, 0, 0 };
  for (int a = 0; a < 3 && periodicBox; ++a)
  {
    length[a] = (axes >> a & 1u) ? periodicBox[2 * a + 1] - periodicBox[2 * a] : 0.0;
  }
  this->Own = own ? own->GetNumberOfPoints() : 0;
  // valid, xmin, xmax, ymin, ymax, zmin, zmax of each rank.
  double box[7] = { 0, 0, 0, 0, 0, 0, 0 };
  if (this->Own > 0)
  {
    box[0] = 1.0;
    own->GetBounds(box + 1);
  }
  std::vector<double> boxes(7 * static_cast<size_t>(this->Ranks));
  this->Controller->AllGather(box, boxes.data(), 7);

  // The reach, widened by a few ulps of the coordinates: a pair the library
  // accepts at distance r (rounded) lies inside the widened box. From all
  // boxes, so that every rank widens alike and partners stay symmetric.
  double scale = 0.0;
  for (int q = 0; q < this->Ranks; ++q)
  {
    for (int a = 1; a < 7 && boxes[7 * q] != 0.0; ++a)
    {
      scale = std::max(scale, std::fabs(boxes[7 * q + a]));
    }
  }
  const double m = reach * (1.0 + 1e-9) + 1e-12 * scale;
  // p in partner box b widened by m, or (periodic axes) in one of its
  // images one box length away.
  auto inside = [&](const double* p, const double* b) {
    for (int a = 0; a < 3; ++a)
    {
      bool in = false;
      for (int k = length[a] > 0.0 ? -1 : 0; k <= (length[a] > 0.0 ? 1 : 0) && !in; ++k)
      {
        const double q = p[a] + k * length[a];
        in = !(q < b[1 + 2 * a] - m || q > b[2 + 2 * a] + m);
      }
      if (!in)
      {
        return false;
      }
    }
    return true;
  };
  this->Partners.clear();
  for (int q = 0; q < this->Ranks && this->Own > 0; ++q)
  {
    const double* b = boxes.data() + 7 * q;
    bool meets = q != this->Me && b[0] != 0.0;
    for (int a = 0; a < 3 && meets; ++a)
    {
      // The gap between the two boxes: the same two differences on both
      // ranks, so both decide alike; along a periodic axis also with the
      // partner's box shifted by -L or +L (the other rank computes the same
      // two sums in the other order: d1 + kL there is d2 - kL here).
      const double d1 = b[1 + 2 * a] - box[2 + 2 * a], d2 = box[1 + 2 * a] - b[2 + 2 * a];
      double gap = std::max(d1, d2);
      if (length[a] > 0.0)
      {
        gap = std::min({ gap, std::max(d1 + length[a], d2 - length[a]),
          std::max(d1 - length[a], d2 + length[a]) });
      }
      meets = gap <= m;
    }
    if (meets)
    {
      this->Partners.push_back(q);
    }
  }

  // The own particles inside each partner's widened box.
  const size_t P = this->Partners.size();
  this->Sent.assign(P, std::vector<vtkIdType>());
  for (vtkIdType i = 0; i < this->Own; ++i)
  {
    double p[3];
    own->GetPoint(i, p);
    for (size_t k = 0; k < P; ++k)
    {
      if (inside(p, boxes.data() + 7 * this->Partners[k]))
      {
        this->Sent[k].push_back(i);
      }
    }
  }

  std::vector<vtkSmartPointer<vtkPolyData>> received(P);
  this->Pairwise([&](size_t k, bool sendFirst) {
    const int q = this->Partners[k];
    vtkNew<vtkPolyData> piece;
    vtkNew<vtkIdList> ids;
    ids->SetNumberOfIds(static_cast<vtkIdType>(this->Sent[k].size()));
    std::copy(this->Sent[k].begin(), this->Sent[k].end(), ids->GetPointer(0));
    vtkNew<vtkPoints> pts;
    pts->SetDataType(own->GetDataType());
    own->GetPoints(ids, pts);
    piece->SetPoints(pts);
    piece->GetPointData()->CopyAllOn();
    piece->GetPointData()->CopyGlobalIdsOn();
    piece->GetPointData()->CopyAllocate(ownData, ids->GetNumberOfIds());
    piece->GetPointData()->CopyData(ownData, ids, vtkIdType(0));
    received[k] = vtkSmartPointer<vtkPolyData>::New();
    if (!sendFirst)
    {
      this->Controller->Receive(received[k], q, HaloTag);
    }
    this->Controller->Send(piece, q, HaloTag);
    if (sendFirst)
    {
      this->Controller->Receive(received[k], q, HaloTag);
    }
  });

  // Own particles, then the halo in partner order, with the point arrays
  // every part has.
  this->Halo = 0;
  this->HaloFrom.assign(P, 0);
  this->HaloSize.assign(P, 0);
  int type = own ? own->GetDataType() : VTK_DOUBLE;
  vtkDataSetAttributes::FieldList fields(static_cast<int>(P + 1));
  fields.IntersectFieldList(ownData);
  for (size_t k = 0; k < P; ++k)
  {
    this->HaloFrom[k] = this->Own + this->Halo;
    this->HaloSize[k] = received[k]->GetNumberOfPoints();
    this->Halo += this->HaloSize[k];
    if (this->HaloSize[k] > 0)
    {
      if (received[k]->GetPoints()->GetDataType() != type)
      {
        type = VTK_DOUBLE;
      }
      fields.IntersectFieldList(received[k]->GetPointData());
    }
  }
  const vtkIdType total = this->Own + this->Halo;
  this->AllPoints = vtkSmartPointer<vtkPoints>::New();
  this->AllPoints->SetDataType(type);
  this->AllPoints->SetNumberOfPoints(total);
  this->AllData = vtkSmartPointer<vtkPointData>::New();
  this->AllData->CopyAllOn();
  this->AllData->CopyGlobalIdsOn();
  this->AllData->CopyAllocate(fields, total);
  if (this->Own > 0)
  {
    this->AllPoints->GetData()->InsertTuples(0, this->Own, 0, own->GetData());
    this->AllData->CopyData(fields, ownData, 0, 0, this->Own, 0);
  }
  int part = 1;
  for (size_t k = 0; k < P; ++k)
  {
    if (this->HaloSize[k] == 0)
    {
      continue;
    }
    this->AllPoints->GetData()->InsertTuples(
      this->HaloFrom[k], this->HaloSize[k], 0, received[k]->GetPoints()->GetData());
    this->AllData->CopyData(
      fields, received[k]->GetPointData(), part++, this->HaloFrom[k], this->HaloSize[k], 0);
  }
}

//------------------------------------------------------------------------------
// 7. The owners' counts of the halo particles.
void vtkSPHNeighborsHalo::ExchangeCounts(const uint32_t* counts)
{
  this->HaloCounts.assign(static_cast<size_t>(this->Halo), 0);
  this->Pairwise([&](size_t k, bool sendFirst) {
    const int q = this->Partners[k];
    std::vector<unsigned int> mine(this->Sent[k].size());
    for (size_t s = 0; s < mine.size(); ++s)
    {
      mine[s] = counts[this->Sent[k][s]];
    }
    // Both sides know the sizes: empty messages are not sent.
    unsigned int* theirs = this->HaloCounts.data() + (this->HaloFrom[k] - this->Own);
    const vtkIdType expect = this->HaloSize[k];
    if (!sendFirst && expect > 0)
    {
      this->Controller->Receive(theirs, expect, q, CountTag);
    }
    if (!mine.empty())
    {
      this->Controller->Send(mine.data(), static_cast<vtkIdType>(mine.size()), q, CountTag);
    }
    if (sendFirst && expect > 0)
    {
      this->Controller->Receive(theirs, expect, q, CountTag);
    }
  });
}

//------------------------------------------------------------------------------
// 8. The output.
bool vtkSPHNeighborsHalo::BuildOutput(vtkPolyData* output, const uint32_t* counts,
  const uint32_t* pairs, vtkIdType npairs, bool vertices, bool lines, std::vector<int>& setOf,
  vtkIdType& drawn, vtkAlgorithm* self)
{
  const vtkIdType n = this->Own;
  const vtkIdType total = n + this->Halo;
  // The key that decides who draws a pair: the GlobalId, or (should an
  // input lose them) the owner's rank, lower rank first.
  vtkDataArray* gids = this->AllData->GetGlobalIds();
  std::vector<long long> gid(static_cast<size_t>(total), this->Me);
  for (vtkIdType i = 0; i < total; ++i)
  {
    if (gids)
    {
      gid[static_cast<size_t>(i)] = static_cast<long long>(gids->GetComponent(i, 0));
    }
  }
  for (size_t k = 0; !gids && k < this->Partners.size(); ++k)
  {
    std::fill_n(gid.begin() + this->HaloFrom[k], this->HaloSize[k], this->Partners[k]);
  }

  // Lines: own-own drawn; own-halo drawn, a ghost unless this rank owns the
  // lower GlobalId; halo-halo dropped. Halo particles used get output ids.
  std::vector<vtkIdType> outId(static_cast<size_t>(this->Halo), -1);
  vtkNew<vtkIdTypeArray> conn;
  std::vector<unsigned char> lineGhost;
  vtkIdList* used = vtkIdList::New();
  drawn = 0;
  if (lines)
  {
    conn->Allocate(2 * npairs);
    lineGhost.reserve(static_cast<size_t>(npairs));
    for (vtkIdType first = 0; first < npairs; first += PairChunk)
    {
      if (self && self->CheckAbort())
      {
        used->Delete();
        return false;
      }
      const vtkIdType last = std::min(npairs, first + PairChunk);
      for (vtkIdType k = first; k < last; ++k)
      {
        const vtkIdType i = pairs[2 * k], j = pairs[2 * k + 1]; // i < j
        if (i >= n)
        {
          continue;
        }
        vtkIdType jo = j;
        unsigned char ghost = 0;
        if (j >= n)
        {
          vtkIdType& o = outId[static_cast<size_t>(j - n)];
          if (o < 0)
          {
            o = n + used->GetNumberOfIds();
            used->InsertNextId(j);
          }
          jo = o;
          ghost = gid[static_cast<size_t>(i)] < gid[static_cast<size_t>(j)]
            ? 0
            : static_cast<unsigned char>(vtkDataSetAttributes::DUPLICATECELL);
        }
        conn->InsertNextValue(i);
        conn->InsertNextValue(jo);
        lineGhost.push_back(ghost);
        drawn += ghost ? 0 : 1;
      }
    }
  }
  this->Used = used->GetNumberOfIds();
  this->DuplicateLines = static_cast<vtkIdType>(lineGhost.size()) - drawn;
  const vtkIdType nOut = n + this->Used;

  // Points and point data: own, then the halo particles used.
  vtkNew<vtkPoints> points;
  points->SetDataType(this->AllPoints->GetDataType());
  points->SetNumberOfPoints(nOut);
  if (n > 0)
  {
    points->GetData()->InsertTuples(0, n, 0, this->AllPoints->GetData());
  }
  vtkNew<vtkIdList> dst;
  dst->SetNumberOfIds(this->Used);
  for (vtkIdType k = 0; k < this->Used; ++k)
  {
    dst->SetId(k, n + k);
  }
  if (this->Used > 0)
  {
    points->GetData()->InsertTuples(dst, used, this->AllPoints->GetData());
  }
  output->SetPoints(points);
  vtkPointData* pd = output->GetPointData();
  pd->Initialize();
  pd->CopyAllOn();
  pd->CopyGlobalIdsOn();
  pd->CopyAllocate(this->AllData, nOut);
  if (n > 0)
  {
    pd->CopyData(this->AllData, 0, n, 0);
  }
  if (this->Used > 0)
  {
    pd->CopyData(this->AllData, used, n);
  }

  uint32_t largest = 0;
  for (vtkIdType i = 0; i < n; ++i)
  {
    largest = std::max(largest, counts[i]);
  }
  for (uint32_t c : this->HaloCounts)
  {
    largest = std::max(largest, c);
  }
  vtkSmartPointer<vtkDataArray> nc;
  if (largest <= static_cast<uint32_t>(VTK_INT_MAX))
  {
    nc = vtkSmartPointer<vtkIntArray>::New();
  }
  else
  {
    nc = vtkSmartPointer<vtkIdTypeArray>::New();
  }
  nc->SetName("NeighborCount");
  nc->SetNumberOfTuples(nOut);
  vtkNew<vtkUnsignedCharArray> pointGhost;
  pointGhost->SetName(vtkDataSetAttributes::GhostArrayName());
  pointGhost->SetNumberOfValues(nOut);
  for (vtkIdType i = 0; i < nOut; ++i)
  {
    const bool own = i < n;
    const vtkIdType h = own ? 0 : used->GetId(i - n) - n;
    nc->SetTuple1(i, own ? counts[i] : this->HaloCounts[static_cast<size_t>(h)]);
    pointGhost->SetValue(
      i, own ? 0 : static_cast<unsigned char>(vtkDataSetAttributes::DUPLICATEPOINT));
  }
  pd->AddArray(nc);
  pd->SetActiveScalars("NeighborCount");
  pd->AddArray(pointGhost);

  if (!setOf.empty())
  {
    std::vector<int> out(setOf.begin(), setOf.begin() + n);
    for (vtkIdType k = 0; k < this->Used; ++k)
    {
      out.push_back(setOf[static_cast<size_t>(used->GetId(k))]);
    }
    setOf.swap(out);
  }
  used->Delete();

  // Cells: vertices of the own points, then the lines; one ghost value each.
  const vtkIdType nVerts = vertices ? n : 0;
  if (vertices)
  {
    vtkNew<vtkIdTypeArray> offsets, vconn;
    offsets->SetNumberOfValues(n + 1);
    vconn->SetNumberOfValues(n);
    for (vtkIdType i = 0; i <= n; ++i)
    {
      offsets->SetValue(i, i);
      if (i < n)
      {
        vconn->SetValue(i, i);
      }
    }
    vtkNew<vtkCellArray> verts;
    verts->SetData(offsets, vconn);
    output->SetVerts(verts);
  }
  const vtkIdType nLines = static_cast<vtkIdType>(lineGhost.size());
  if (lines)
  {
    vtkNew<vtkIdTypeArray> offsets;
    offsets->SetNumberOfValues(nLines + 1);
    for (vtkIdType k = 0; k <= nLines; ++k)
    {
      offsets->SetValue(k, 2 * k);
    }
    vtkNew<vtkCellArray> cells;
    cells->SetData(offsets, conn);
    output->SetLines(cells);
  }
  vtkNew<vtkUnsignedCharArray> cellGhost;
  cellGhost->SetName(vtkDataSetAttributes::GhostArrayName());
  cellGhost->SetNumberOfValues(nVerts + nLines);
  std::fill_n(cellGhost->GetPointer(0), nVerts, static_cast<unsigned char>(0));
  std::copy(lineGhost.begin(), lineGhost.end(), cellGhost->GetPointer(0) + nVerts);
  output->GetCellData()->AddArray(cellGhost);
  return true;
}
