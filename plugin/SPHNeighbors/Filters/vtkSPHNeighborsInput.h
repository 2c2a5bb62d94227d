/*
 * vtkSPHNeighborsInput: gathering the input of vtkSPHNeighbors into one set
 * of points and point data (private to the filter library, not installed).
 *
 * Phases, in the order the filter calls them:
 *   1. leaves     every input connection: a point set is a block of its own;
 *                 composite data sets are walked depth first, in
 *                 vtkCompositeDataIterator's order, into their non-empty
 *                 point-set leaves, each with its block (a leaf of a
 *                 multiblock, a partitioned data set with all its partitions,
 *                 or an input connection) and its "/"-joined name; a leaf that
 *                 holds points and is not a point set is an error
 *   2. append     one point set is used in place (its vtkPoints and point data
 *                 are shared with the output); several are appended, leaf
 *                 after leaf, with the point arrays they all have
 *   3. positions  the coordinates as sphnb_positions: in place when float or
 *                 double (vtkPoints are packed xyz), else a double copy
 * Plus the array-name helpers the radius and point-set steps share.
 */
#ifndef vtkSPHNeighborsInput_h
#define vtkSPHNeighborsInput_h

#include "vtkSmartPointer.h"
#include "vtkType.h"

#include "sphnb/sphnb.h"

#include <string>
#include <vector>

class vtkDataArray;
class vtkDataSetAttributes;
class vtkDoubleArray;
class vtkInformationVector;
class vtkPointSet;
class vtkPoints;

/** A non-empty point-set leaf of the input and the block it belongs to: the
 * unit of PointSets = One set per block. */
struct vtkSPHNeighborsLeaf
{
  vtkPointSet* Data;
  std::string Name; // names of the block and its parents, "/"-joined
  int Block;
};

class vtkSPHNeighborsInput
{
public:
  /**
   * 1, 2. The points of every connection of `inputs`. False with `error` (a
   * message for the user) for an input that is not made of point sets.
   * Points stays null for empty input made of composite data sets.
   */
  bool Gather(vtkInformationVector* inputs, std::string& error);

  vtkSmartPointer<vtkPoints> Points;
  vtkSmartPointer<vtkDataSetAttributes> PointData;
  std::vector<vtkSPHNeighborsLeaf> Leaves;

  /**
   * 3. The positions of `points` for sphnb, valid while `points` lives and
   * until the next call (a converted copy is kept here).
   */
  sphnb_positions Positions(vtkPoints* points);

  ///@{
  /** Names: lower case; empty, "None", "Auto" or "(auto)"; integer arrays. */
  static std::string Lower(const char* s);
  static bool IsAutoName(const char* s);
  static bool IsIntegerArray(vtkDataArray* a);
  ///@}

private:
  vtkSmartPointer<vtkDoubleArray> Converted;
};

#endif
