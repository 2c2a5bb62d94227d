// vtkSPHNeighborsInput: the phases are named at the top of vtkSPHNeighborsInput.h.
#include "vtkSPHNeighborsInput.h"

#include "vtkAOSDataArrayTemplate.h"
#include "vtkCompositeDataIterator.h"
#include "vtkCompositeDataSet.h"
#include "vtkDataSetAttributes.h"
#include "vtkDoubleArray.h"
#include "vtkInformation.h"
#include "vtkInformationVector.h"
#include "vtkMultiBlockDataSet.h"
#include "vtkPartitionedDataSet.h"
#include "vtkPartitionedDataSetCollection.h"
#include "vtkPointData.h"
#include "vtkPointSet.h"
#include "vtkPoints.h"

#include <cctype>

namespace
{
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
  std::vector<vtkSPHNeighborsLeaf>& leaves, std::string& error)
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
void AppendLeaves(const std::vector<vtkSPHNeighborsLeaf>& leaves,
  vtkSmartPointer<vtkPoints>& points,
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
  for (const vtkSPHNeighborsLeaf& leaf : leaves)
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
  for (const vtkSPHNeighborsLeaf& leaf : leaves)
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
} // namespace

//------------------------------------------------------------------------------
// 1, 2. Leaves, appended.
bool vtkSPHNeighborsInput::Gather(vtkInformationVector* inputs, std::string& error)
{
  vtkSmartPointer<vtkPoints>& points = this->Points;
  vtkSmartPointer<vtkDataSetAttributes>& pointData = this->PointData;
  std::vector<vtkSPHNeighborsLeaf>& leaves = this->Leaves;
  points = nullptr;
  pointData = nullptr;
  leaves.clear();
  vtkDataObject* input = vtkDataObject::GetData(inputs, 0);
  const int nInputs = inputs->GetNumberOfInformationObjects();
  int nextBlock = 0;
  for (int k = 0; k < nInputs; ++k)
  {
    vtkDataObject* obj = vtkDataObject::GetData(inputs, k);
    if (!obj)
    {
      continue;
    }
    const std::string name = nInputs > 1 ? "input " + std::to_string(k) : std::string("input");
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
        return false;
      }
    }
    else
    {
      error = std::string("the input is a ") + obj->GetClassName() +
        ", not a point set: SPH Neighbors needs particles (vtkPolyData, "
        "vtkUnstructuredGrid, ...); convert tables with Table To Points";
      return false;
    }
  }
  if (!(nInputs == 1 && input && vtkPointSet::SafeDownCast(input)))
  {
    AppendLeaves(leaves, points, pointData);
  }
  return true;
}

//------------------------------------------------------------------------------
// 3. Positions in place when float or double.
sphnb_positions vtkSPHNeighborsInput::Positions(vtkPoints* pts)
{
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
    this->Converted = vtkSmartPointer<vtkDoubleArray>::New();
    this->Converted->SetNumberOfComponents(3);
    this->Converted->SetNumberOfTuples(pts->GetNumberOfPoints());
    for (vtkIdType i = 0; i < pts->GetNumberOfPoints(); ++i)
    {
      this->Converted->SetTuple(i, coords->GetTuple3(i));
    }
    p.data = this->Converted->GetPointer(0);
    p.type = SPHNB_FLOAT64;
  }
  return p;
}

//------------------------------------------------------------------------------
std::string vtkSPHNeighborsInput::Lower(const char* s)
{
  std::string r(s ? s : "");
  for (char& c : r)
  {
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  return r;
}

bool vtkSPHNeighborsInput::IsAutoName(const char* s)
{
  if (!s || !*s)
  {
    return true;
  }
  const std::string l = Lower(s);
  return l == "none" || l == "auto" || l == "(auto)";
}

bool vtkSPHNeighborsInput::IsIntegerArray(vtkDataArray* a)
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
