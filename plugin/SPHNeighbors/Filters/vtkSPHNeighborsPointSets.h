/*
 * vtkSPHNeighborsPointSets: the point sets of vtkSPHNeighbors and which of
 * their combinations are searched (private to the filter library, not
 * installed).
 *
 * Phases, in the order the filter calls them:
 *   1. sets       PointSets: all points one set; one set per block (blocks
 *                 are contiguous in the appended points; ids 0, 1, ... in
 *                 input order); or one set per value of SetIdArray (named,
 *                 or Auto: Type, ParticleType, Mk, PointSet), values in order
 *                 of first appearance; the set of each particle, in the
 *                 output's order; at most SPHNB_MAX_SETS
 *   2. boundary   the DualSPHysics heuristics: a set is boundary when its
 *                 block name contains "bound" (any case) or when all its
 *                 particles have Type 0 or 1 (fixed or moving boundary)
 *   3. table      the activation table from ActivePairs in the library's
 *                 grammar (sphnb_parse_table): Auto = every combination but
 *                 boundary -> boundary when a set is boundary and another is
 *                 not, All, or "q:c, ..." (unknown ids noted, not errors)
 *   4. mask       MaskArray: 0 = neither query nor candidate
 *   5. agree      in parallel (collective): one list of sets over all ranks
 *                 (blocks by index, values by value), each particle's set
 *                 renumbered, the table rebuilt from the whole list
 *   6. report     after the search: the PointSet array, the set field data,
 *                 the (query, candidate) pairs searched and a summary in the
 *                 log (a warning only for ids in ActivePairs that match no set)
 */
#ifndef vtkSPHNeighborsPointSets_h
#define vtkSPHNeighborsPointSets_h

#include "vtkType.h"

#include <cstdint>
#include <string>
#include <vector>

class vtkDataSetAttributes;
class vtkPolyData;
class vtkSPHNeighbors;
class vtkSPHNeighborsHalo;
struct vtkSPHNeighborsLeaf;

/** The point sets of one execution, in the library's order, and what is searched. */
struct vtkSPHNeighborsSetPlan
{
  std::vector<int> Ids;              // set id of each set
  std::vector<long long> Keys;       // block index / set-id value (agreed across ranks)
  std::vector<std::string> Names;    // what the set is
  std::vector<std::string> Boundary; // why it is boundary; "" if not
  std::vector<vtkIdType> Sizes;      // particles in each set
  std::vector<int> Of;               // set of each particle, output order (empty: one set)
  std::vector<uint8_t> Active;       // [q * S + c]
  std::string ActiveSource;          // where the table came from
  bool AutoOff = false;              // Auto switched boundary -> boundary off
  std::vector<uint8_t> Mask;         // SPHNB_MASK_* per particle, output order; empty: none
  vtkIdType MaskedOut = 0;
  std::string Notes;                 // warnings (unknown ids in ActivePairs)
};

class vtkSPHNeighborsPointSets
{
public:
  /**
   * 1-4. The plan from `self`'s properties for the `n` points `pd` of
   * `leaves`; false with `error` for a property that cannot be applied.
   */
  static bool Plan(vtkSPHNeighbors* self, const std::vector<vtkSPHNeighborsLeaf>& leaves,
    vtkDataSetAttributes* pd, vtkIdType n, vtkSPHNeighborsSetPlan& plan, std::string& error);

  /** 5. The plan of all ranks (collective); false with `error`, the same on every rank. */
  static bool Agree(vtkSPHNeighborsHalo& halo, vtkSPHNeighbors* self,
    vtkSPHNeighborsSetPlan& plan, std::string& error);

  /** Whether every combination is searched. */
  static bool EveryCombination(const vtkSPHNeighborsSetPlan& plan);

  /** 6. The (query, candidate) ids searched, two per combination. */
  static std::vector<int> ActivePairs(const vtkSPHNeighborsSetPlan& plan);

  /**
   * 6. PointSet, the set field data and the summary (to the log; a warning
   * on `self` when ActivePairs named ids that match no set), when the sets
   * are more than all points in one; `report` on one rank only.
   */
  static void Report(vtkSPHNeighbors* self, const vtkSPHNeighborsSetPlan& plan,
    vtkPolyData* output, bool report);

  /**
   * The summary: "set 0 'fluid' (592 particles), ...; searched 0->0, 0->1,
   * 1->0; not searched 1->1 [source]".
   */
  static std::string Describe(const vtkSPHNeighborsSetPlan& plan, const char* maskName);
};

#endif
