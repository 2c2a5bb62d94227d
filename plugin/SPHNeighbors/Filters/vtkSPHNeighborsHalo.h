/*
 * vtkSPHNeighborsHalo: the parallel step of vtkSPHNeighbors (private to the
 * filter library, not installed).
 *
 * On N > 1 ranks each rank holds a piece of the particles. So that every
 * owned particle gets all its neighbours (the serial answer), each rank also
 * searches the particles of other ranks within the search reach of its own
 * (the halo). Phases 1 to 5 and 7 are collective: every rank makes the same
 * calls in the same order, with or without particles, so nobody waits alone
 * in a collective; 8 (and HasGhostPoints) are local.
 *
 * Phases, in the order the filter calls them:
 *   1. vote      Agree(ok): before each collective phase, an AllReduce of an
 *                error flag; a rank that failed votes false and every rank
 *                stops (nobody hangs in the next collective)
 *   2. reduce    Max / Min / Sum / GatherText / GatherValues: the radius
 *                (largest h, the spacing samples), the point counts, the
 *                point-set list
 *   3. ids       GlobalIds: the input's point GlobalIds when every rank with
 *                points has them, else generated: the rank's offset (an
 *                exclusive scan of the point counts) + the local index
 *   4. boxes     AllGather of the ranks' bounding boxes; the partners of a
 *                rank are the ranks whose box, expanded by the reach, meets
 *                its own (a symmetric relation); in a periodic box also
 *                through a shift of one box length along a periodic axis
 *   5. exchange  to each partner the own particles within the reach of that
 *                partner's box, in a periodic box of it or of its images
 *                (sent as they are: the search takes the nearest image
 *                itself) (positions and every point array, the set and
 *                mask bytes included) as one vtkPolyData message; exchanges
 *                run pairwise in ascending partner order, the lower rank
 *                sending first, so blocking sends cannot deadlock. Result:
 *                own particles, then the halo, partner after partner. (The
 *                spacing estimate of Radius 0 also exchanges positions alone,
 *                once per cell size it tries.)
 *   6. search    (the filter) over own + halo particles
 *   7. counts    back to each partner the NeighborCount of the particles it
 *                sent, so the ghost copies carry their owner's (serial) count
 *   8. output    own particles in their order, then only the halo particles
 *                the lines use (vtkGhostType DUPLICATEPOINT); lines own-own,
 *                and own-halo flagged DUPLICATECELL unless this rank owns the
 *                lower GlobalId (both ranks find such a pair, exactly one
 *                draws it unflagged); halo-halo pairs are dropped
 */
#ifndef vtkSPHNeighborsHalo_h
#define vtkSPHNeighborsHalo_h

#include "vtkSmartPointer.h"
#include "vtkType.h"

#include <cstdint>
#include <string>
#include <vector>

class vtkAlgorithm;
class vtkDataArray;
class vtkDataSetAttributes;
class vtkMultiProcessController;
class vtkPointData;
class vtkPoints;
class vtkPolyData;

class vtkSPHNeighborsHalo
{
public:
  /** nullptr unless `controller` has more than one process. */
  static vtkSPHNeighborsHalo* For(vtkMultiProcessController* controller);

  int Rank() const { return this->Me; }
  int Size() const { return this->Ranks; }

  ///@{
  /** 1, 2. Collective votes and reductions (same value on every rank). */
  bool Agree(bool ok);
  double Max(double v);
  double Min(double v);
  long long Sum(long long v);
  std::vector<std::string> GatherText(const std::string& text);
  std::vector<double> GatherValues(const std::vector<double>& values); // all ranks', in rank order
  ///@}

  /**
   * Whether `pd` flags points DUPLICATEPOINT in vtkGhostType: another rank
   * owns them, so they would be searched twice (not collective).
   */
  static bool HasGhostPoints(vtkDataSetAttributes* pd);

  /**
   * 3. The GlobalIds of the `n` own points (attribute GlobalIds of `pd`, or
   * generated and named GlobalPointIds); `generated` says which.
   */
  vtkSmartPointer<vtkDataArray> GlobalIds(vtkDataSetAttributes* pd, vtkIdType n, bool& generated);

  /**
   * 4, 5. Sends the own particles within `reach` of each partner's box,
   * receives the halo. `ownData` must hold the GlobalIds attribute.
   */
  // axes (SPHNB_PERIODIC_*) and box (xmin xmax ymin ymax zmin zmax, the
  // same on every rank): the periodic box the search runs in, or axes 0.
  void Exchange(vtkPoints* own, vtkPointData* ownData, double reach, unsigned axes = 0,
    const double* box = nullptr);

  /** Own + halo particles and their point data (common arrays), own first. */
  vtkPoints* Points() const { return this->AllPoints; }
  vtkPointData* PointData() const { return this->AllData; }
  vtkIdType OwnCount() const { return this->Own; }
  vtkIdType HaloCount() const { return this->Halo; }
  vtkIdType SentCount() const;
  int PartnerCount() const { return static_cast<int>(this->Partners.size()); }

  /** 7. NeighborCount of the halo particles from their owners. */
  void ExchangeCounts(const uint32_t* counts);

  /**
   * 8. The output: points, point data (plus NeighborCount, the active
   * scalars, and vtkGhostType), vertex cells of the own points, lines and
   * the cell vtkGhostType. `pairs` (i, j), i < j, index own + halo particles;
   * `setOf` (the set of each own + halo particle, or empty) becomes the set
   * of each output point. `drawn` = the lines not flagged ghost. False when
   * `self` was aborted (checked every few million pairs).
   */
  bool BuildOutput(vtkPolyData* output, const uint32_t* counts, const uint32_t* pairs,
    vtkIdType npairs, bool vertices, bool lines, std::vector<int>& setOf, vtkIdType& drawn,
    vtkAlgorithm* self);

  vtkIdType GhostPointsUsed() const { return this->Used; }
  vtkIdType GhostLines() const { return this->DuplicateLines; }

  ~vtkSPHNeighborsHalo();

private:
  explicit vtkSPHNeighborsHalo(vtkMultiProcessController* c);
  vtkSPHNeighborsHalo(const vtkSPHNeighborsHalo&) = delete;
  void operator=(const vtkSPHNeighborsHalo&) = delete;
  template <typename Fn>
  void Pairwise(Fn exchange); // exchange(partner, sendFirst) in the deadlock-free order

  vtkMultiProcessController* Controller;
  int Me = 0;
  int Ranks = 1;
  vtkIdType Own = 0;
  vtkIdType Halo = 0;
  vtkIdType Used = 0;
  vtkIdType DuplicateLines = 0;
  std::vector<int> Partners;                 // ascending
  std::vector<std::vector<vtkIdType>> Sent;  // own ids sent, per partner
  std::vector<vtkIdType> HaloFrom;           // first halo index of each partner
  std::vector<vtkIdType> HaloSize;           // halo particles from each partner
  std::vector<uint32_t> HaloCounts;          // NeighborCount of each halo particle
  vtkSmartPointer<vtkPoints> AllPoints;
  vtkSmartPointer<vtkPointData> AllData;
};

#endif
