// vtkSPHNeighborsPointSets: the phases are named at the top of vtkSPHNeighborsPointSets.h.
#include "vtkSPHNeighborsPointSets.h"

#include "vtkDataArray.h"
#include "vtkDataSetAttributes.h"
#include "vtkFieldData.h"
#include "vtkIntArray.h"
#include "vtkLogger.h"
#include "vtkNew.h"
#include "vtkPointData.h"
#include "vtkPointSet.h"
#include "vtkPolyData.h"
#include "vtkSPHNeighbors.h"
#include "vtkSPHNeighborsHalo.h"
#include "vtkSPHNeighborsInput.h"
#include "vtkStringArray.h"

#include "sphnb/sphnb.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace
{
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
    if (a && a->GetName() && vtkSPHNeighborsInput::Lower(a->GetName()) == "type" &&
      a->GetNumberOfComponents() == 1 &&
      vtkSPHNeighborsInput::IsIntegerArray(a) && a->GetNumberOfTuples() > 0)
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
  return vtkSPHNeighborsInput::Lower(name.c_str()).find("bound") != std::string::npos;
}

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
bool PlanTable(const char* activeText, vtkSPHNeighborsSetPlan& plan, std::ostringstream& notes,
  std::string& error)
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
  const std::vector<vtkSPHNeighborsLeaf>& leaves, vtkDataSetAttributes* pd, vtkIdType n,
  vtkSPHNeighborsSetPlan& plan,
  std::string& error)
{
  plan = vtkSPHNeighborsSetPlan();
  std::ostringstream notes;
  if (mode == vtkSPHNeighbors::POINT_SETS_BLOCKS && !leaves.empty())
  {
    std::vector<int> blockSet;  // block of each set
    std::vector<bool> typeAll; // every leaf of the set is DualSPHysics boundary
    plan.Of.reserve(static_cast<size_t>(n));
    for (const vtkSPHNeighborsLeaf& leaf : leaves)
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
    if (!vtkSPHNeighborsInput::IsAutoName(setIdName))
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
          if (a && a->GetName() && vtkSPHNeighborsInput::Lower(a->GetName()) == want &&
            a->GetNumberOfComponents() == 1 &&
            vtkSPHNeighborsInput::IsIntegerArray(a))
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
  if (!vtkSPHNeighborsInput::IsAutoName(maskName) && n > 0)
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
bool AgreeOnSets(vtkSPHNeighborsHalo& halo, int mode, const char* activeText,
  vtkSPHNeighborsSetPlan& plan,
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
  vtkSPHNeighborsSetPlan all;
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
  vtkSPHNeighborsSetPlan merged = plan;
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
std::string DescribePlan(const vtkSPHNeighborsSetPlan& plan, const char* maskName)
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
bool vtkSPHNeighborsPointSets::Plan(vtkSPHNeighbors* self,
  const std::vector<vtkSPHNeighborsLeaf>& leaves, vtkDataSetAttributes* pd, vtkIdType n,
  vtkSPHNeighborsSetPlan& plan, std::string& error)
{
  return PlanSets(self->GetPointSets(), self->GetSetIdArray(),
    self->GetActivePairs() ? self->GetActivePairs() : "", self->GetMaskArray(), leaves, pd, n, plan,
    error);
}

bool vtkSPHNeighborsPointSets::Agree(vtkSPHNeighborsHalo& halo, vtkSPHNeighbors* self,
  vtkSPHNeighborsSetPlan& plan, std::string& error)
{
  return AgreeOnSets(
    halo, self->GetPointSets(), self->GetActivePairs() ? self->GetActivePairs() : "", plan, error);
}

std::string vtkSPHNeighborsPointSets::Describe(
  const vtkSPHNeighborsSetPlan& plan, const char* maskName)
{
  return DescribePlan(plan, maskName);
}

bool vtkSPHNeighborsPointSets::EveryCombination(const vtkSPHNeighborsSetPlan& plan)
{
  return std::all_of(plan.Active.begin(), plan.Active.end(), [](uint8_t a) { return a != 0; });
}

std::vector<int> vtkSPHNeighborsPointSets::ActivePairs(const vtkSPHNeighborsSetPlan& plan)
{
  const size_t S = plan.Ids.size();
  std::vector<int> pairs;
  for (size_t q = 0; q < S; ++q)
  {
    for (size_t c = 0; c < S; ++c)
    {
      if (plan.Active[q * S + c])
      {
        pairs.push_back(plan.Ids[q]);
        pairs.push_back(plan.Ids[c]);
      }
    }
  }
  return pairs;
}

//------------------------------------------------------------------------------
// 6. The point sets in the output: PointSet, field data and a summary.
void vtkSPHNeighborsPointSets::Report(
  vtkSPHNeighbors* self, const vtkSPHNeighborsSetPlan& plan, vtkPolyData* output, bool report)
{
  if (!(self->GetPointSets() != vtkSPHNeighbors::POINT_SETS_ALL || !plan.Mask.empty() ||
        !EveryCombination(plan)))
  {
    return;
  }
  const size_t S = plan.Ids.size();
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
  vtkFieldData* fd = output->GetFieldData();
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
  const std::vector<int> pairs = ActivePairs(plan);
  vtkNew<vtkIntArray> active;
  active->SetName("SPHNeighborsActivePairs");
  active->SetNumberOfComponents(2);
  active->SetComponentName(0, "query");
  active->SetComponentName(1, "candidate");
  active->SetNumberOfTuples(static_cast<vtkIdType>(pairs.size() / 2));
  for (size_t k = 0; k < pairs.size(); ++k)
  {
    active->SetValue(static_cast<vtkIdType>(k), pairs[k]);
  }
  fd->AddArray(active);
  const std::string summary = DescribePlan(plan, self->GetMaskArray());
  vtkNew<vtkStringArray> source;
  source->SetName("SPHNeighborsActivePairsSource");
  source->InsertNextValue(plan.ActiveSource);
  fd->AddArray(source);
  vtkNew<vtkStringArray> described;
  described->SetName("SPHNeighborsPointSetsSummary");
  described->InsertNextValue(summary);
  fd->AddArray(described);
  if (!report)
  {
    return; // in parallel every rank has the same list: rank 0 reports it
  }
  const char* const hint =
    plan.AutoOff ? "; set ActivePairs to All to search every combination" : "";
  if (!plan.Notes.empty())
  {
    // Ids that match nothing: a warning (a frame may lack an Mk, or a typo).
    vtkWarningWithObjectMacro(self, << plan.Notes << summary << hint);
  }
  else
  {
    // The sets and what Auto chose: information, in the log.
    vtkLog(INFO, << summary << hint);
  }
}
