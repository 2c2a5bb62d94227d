// TestSPHNeighbors: vtkSPHNeighbors against a double-precision brute force.
//
// Every check failing makes the test fail. Cases:
//   1. double polydata: counts, pairs (= lines, as a set), arrays passed
//      through, input points shared, field data, active scalars;
//   2. GenerateLines off: the same counts and no lines;
//   3. float unstructured grid (SPlisHSPlasH-like input);
//   4. multiblock of two point sets: one search over all points, common
//      arrays passed, arrays of one block only dropped;
//   5. Radius 0 with an "h" array: radius = SupportFactor x max h;
//   6. Radius 0 without h: 2 x median nearest-neighbour distance (lattice);
//   7. a NaN position and a multiblock with an image block: an error with
//      the library's message, an empty output, no crash;
//   8. abort from a progress observer: empty output, a later run works;
//   9. an output stays valid after the filter runs again and is deleted;
//  10. the GLSL backend, when compiled in and usable, gives the same answer;
//  11. point sets: a multiblock fluid + "boundary" with boundary -> boundary
//      off by default, "All", one-way tables, two inputs told apart by a
//      DualSPHysics-like Type array, an interleaved set-id array, masks, and
//      the errors and warnings of bad settings, each against a brute force
//      applying the same rules.
#include "vtkSPHNeighbors.h"

#include "vtkCellArray.h"
#include "vtkCommand.h"
#include "vtkCompositeDataSet.h"
#include "vtkInformation.h"
#include "vtkDoubleArray.h"
#include "vtkExecutive.h"
#include "vtkFieldData.h"
#include "vtkFloatArray.h"
#include "vtkIdList.h"
#include "vtkImageData.h"
#include "vtkIntArray.h"
#include "vtkMultiBlockDataSet.h"
#include "vtkNew.h"
#include "vtkPointData.h"
#include "vtkPoints.h"
#include "vtkPolyData.h"
#include "vtkSmartPointer.h"
#include "vtkStringArray.h"
#include "vtkUnsignedCharArray.h"
#include "vtkUnstructuredGrid.h"

#include "sphnb/sphnb.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <algorithm>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace
{
int failures = 0;

#define CHECK(cond, ...)                                                                           \
  do                                                                                               \
  {                                                                                                \
    if (!(cond))                                                                                   \
    {                                                                                              \
      std::fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);                         \
      std::fprintf(stderr, __VA_ARGS__);                                                           \
      std::fprintf(stderr, "\n");                                                                  \
      ++failures;                                                                                  \
    }                                                                                              \
  } while (0)

struct Reference
{
  std::vector<long long> counts;
  std::vector<std::pair<vtkIdType, vtkIdType>> pairs; // i < j, sorted by i then j
};

// The neighbour definition of sphnb.h, literally: double, left to right.
Reference BruteForce(vtkPoints* points, double r)
{
  Reference ref;
  const vtkIdType n = points->GetNumberOfPoints();
  ref.counts.assign(static_cast<size_t>(n), 0);
  std::vector<double> x(static_cast<size_t>(3 * n));
  for (vtkIdType i = 0; i < n; ++i)
  {
    points->GetPoint(i, &x[static_cast<size_t>(3 * i)]);
  }
  const double r2 = r * r;
  for (vtkIdType i = 0; i < n; ++i)
  {
    for (vtkIdType j = i + 1; j < n; ++j)
    {
      volatile double dx = x[3 * i] - x[3 * j];
      volatile double dy = x[3 * i + 1] - x[3 * j + 1];
      volatile double dz = x[3 * i + 2] - x[3 * j + 2];
      volatile double dxx = dx * dx;
      volatile double dyy = dy * dy;
      volatile double dzz = dz * dz;
      volatile double s = dxx + dyy;
      volatile double d2 = s + dzz;
      if (d2 <= r2)
      {
        ++ref.counts[i];
        ++ref.counts[j];
        ref.pairs.emplace_back(i, j);
      }
    }
  }
  return ref;
}

// The rules of sphnb_search_sets(): set[i] in 0 .. S-1, active[q * S + c],
// mask (empty: all active) 0 = neither query nor candidate.
Reference BruteForceSets(vtkPoints* points, double r, const std::vector<int>& set, int S,
  const std::vector<uint8_t>& active, const std::vector<uint8_t>& mask)
{
  const Reference all = BruteForce(points, r);
  Reference ref;
  ref.counts.assign(all.counts.size(), 0);
  for (const auto& p : all.pairs)
  {
    const size_t i = static_cast<size_t>(p.first), j = static_cast<size_t>(p.second);
    const bool on = mask.empty() || (mask[i] && mask[j]);
    const bool ij = on && active[static_cast<size_t>(set[i] * S + set[j])];
    const bool ji = on && active[static_cast<size_t>(set[j] * S + set[i])];
    ref.counts[i] += ij ? 1 : 0;
    ref.counts[j] += ji ? 1 : 0;
    if (ij || ji)
    {
      ref.pairs.push_back(p);
    }
  }
  return ref;
}

std::string PairsText(const std::vector<int>& v)
{
  std::string s;
  for (int x : v)
  {
    s += std::to_string(x) + " ";
  }
  return s;
}

class ErrorCatcher : public vtkCommand
{
public:
  static ErrorCatcher* New() { return new ErrorCatcher; }
  void Execute(vtkObject*, unsigned long, void* data) override
  {
    ++this->Count;
    this->Message = data ? static_cast<const char*>(data) : "";
  }
  int Count = 0;
  std::string Message;
};

class ProgressLog : public vtkCommand
{
public:
  static ProgressLog* New() { return new ProgressLog; }
  void Execute(vtkObject*, unsigned long, void* data) override
  {
    this->Values.push_back(*static_cast<double*>(data));
  }
  std::vector<double> Values;
};

class Aborter : public vtkCommand
{
public:
  static Aborter* New() { return new Aborter; }
  void Execute(vtkObject* caller, unsigned long, void*) override
  {
    if (this->Armed)
    {
      static_cast<vtkAlgorithm*>(caller)->SetAbortExecute(1);
    }
  }
  bool Armed = true;
};

// Jittered lattice with spacing s, plus one duplicate of point 0.
vtkSmartPointer<vtkPoints> Cloud(int nx, int ny, int nz, double s, double jitter, int type)
{
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-jitter * s, jitter * s);
  auto pts = vtkSmartPointer<vtkPoints>::New();
  pts->SetDataType(type);
  for (int k = 0; k < nz; ++k)
  {
    for (int j = 0; j < ny; ++j)
    {
      for (int i = 0; i < nx; ++i)
      {
        pts->InsertNextPoint(i * s + u(rng), j * s + u(rng), k * s + u(rng));
      }
    }
  }
  pts->InsertNextPoint(pts->GetPoint(0));
  return pts;
}

vtkDataArray* Counts(vtkPolyData* out)
{
  return out->GetPointData()->GetArray("NeighborCount");
}

void CompareCounts(vtkPolyData* out, const Reference& ref, const char* what)
{
  vtkDataArray* c = Counts(out);
  CHECK(c != nullptr, "%s: no NeighborCount", what);
  if (!c)
  {
    return;
  }
  CHECK(c->GetNumberOfTuples() == static_cast<vtkIdType>(ref.counts.size()),
    "%s: %lld counts for %zu points", what, static_cast<long long>(c->GetNumberOfTuples()),
    ref.counts.size());
  int bad = 0;
  for (vtkIdType i = 0; i < c->GetNumberOfTuples() && i < static_cast<vtkIdType>(ref.counts.size());
       ++i)
  {
    if (static_cast<long long>(c->GetTuple1(i)) != ref.counts[static_cast<size_t>(i)] && bad++ < 5)
    {
      CHECK(false, "%s: count[%lld] = %g, brute force %lld", what, static_cast<long long>(i),
        c->GetTuple1(i), ref.counts[static_cast<size_t>(i)]);
    }
  }
  CHECK(bad == 0, "%s: %d counts differ", what, bad);
}

void CompareLines(vtkPolyData* out, const Reference& ref, const char* what)
{
  CHECK(out->GetNumberOfLines() == static_cast<vtkIdType>(ref.pairs.size()),
    "%s: %lld lines, %zu pairs", what, static_cast<long long>(out->GetNumberOfLines()),
    ref.pairs.size());
  // Lines come in the search's order (unspecified): compare them sorted,
  // each as (i, j) with i < j.
  vtkCellArray* lines = out->GetLines();
  vtkNew<vtkIdList> ids;
  std::vector<std::pair<vtkIdType, vtkIdType>> got;
  int bad = 0;
  for (vtkIdType k = 0; k < lines->GetNumberOfCells(); ++k)
  {
    lines->GetCellAtId(k, ids);
    if ((ids->GetNumberOfIds() != 2 || ids->GetId(0) >= ids->GetId(1)) && bad++ < 5)
    {
      CHECK(false, "%s: line %lld is not a pair (i, j) with i < j", what,
        static_cast<long long>(k));
    }
    got.emplace_back(ids->GetId(0), ids->GetNumberOfIds() > 1 ? ids->GetId(1) : -1);
  }
  std::sort(got.begin(), got.end());
  for (size_t k = 0; k < got.size() && k < ref.pairs.size(); ++k)
  {
    const auto& p = ref.pairs[k];
    if (got[k] != p && bad++ < 5)
    {
      CHECK(false, "%s: sorted line %zu is (%lld, %lld), pair (%lld, %lld)", what, k,
        static_cast<long long>(got[k].first), static_cast<long long>(got[k].second),
        static_cast<long long>(p.first), static_cast<long long>(p.second));
    }
  }
  CHECK(bad == 0, "%s: %d lines differ", what, bad);
}

std::string FieldString(vtkPolyData* out, const char* name)
{
  vtkStringArray* a = vtkStringArray::SafeDownCast(out->GetFieldData()->GetAbstractArray(name));
  return a && a->GetNumberOfValues() > 0 ? a->GetValue(0) : std::string();
}

double FieldDouble(vtkPolyData* out, const char* name)
{
  vtkDataArray* a = out->GetFieldData()->GetArray(name);
  return a && a->GetNumberOfTuples() > 0 ? a->GetTuple1(0) : std::nan("");
}
} // namespace

int TestSPHNeighbors(int, char*[])
{
  const double r = 0.09;
  vtkSmartPointer<vtkPoints> pts = Cloud(14, 12, 10, 0.05, 0.3, VTK_DOUBLE);
  const vtkIdType n = pts->GetNumberOfPoints();
  const Reference ref = BruteForce(pts, r);

  vtkNew<vtkPolyData> pd;
  pd->SetPoints(pts);
  vtkNew<vtkFloatArray> vel;
  vel->SetName("velocity");
  vel->SetNumberOfComponents(3);
  vel->SetNumberOfTuples(n);
  vtkNew<vtkIntArray> idArray;
  idArray->SetName("id");
  idArray->SetNumberOfTuples(n);
  for (vtkIdType i = 0; i < n; ++i)
  {
    vel->SetTuple3(i, i, -i, 0.5 * i);
    idArray->SetValue(i, static_cast<int>(1000 + i));
  }
  pd->GetPointData()->AddArray(vel);
  pd->GetPointData()->SetScalars(idArray);
  vtkNew<vtkDoubleArray> timeValue;
  timeValue->SetName("TimeValue");
  timeValue->InsertNextValue(1.25);
  pd->GetFieldData()->AddArray(timeValue);

  // 1. Double polydata.
  vtkNew<vtkSPHNeighbors> f;
  f->SetInputData(pd);
  f->SetRadius(r);
  f->SetBackendToCPU();
  f->Update();
  vtkPolyData* out = f->GetOutput();
  CHECK(out->GetNumberOfPoints() == n, "%lld points", static_cast<long long>(out->GetNumberOfPoints()));
  CHECK(out->GetPoints() == pts.GetPointer(), "input points not shared");
  CompareCounts(out, ref, "double");
  CompareLines(out, ref, "double");
  CHECK(out->GetNumberOfVerts() == n, "%lld verts", static_cast<long long>(out->GetNumberOfVerts()));
  CHECK(out->GetPointData()->GetScalars() == Counts(out), "NeighborCount is not the active scalars");
  vtkDataArray* v2 = out->GetPointData()->GetArray("velocity");
  CHECK(v2 && v2->GetNumberOfComponents() == 3 && v2->GetTuple3(7)[1] == -7.0, "velocity not passed");
  vtkDataArray* id2 = out->GetPointData()->GetArray("id");
  CHECK(id2 && id2->GetTuple1(n - 1) == 1000.0 + (n - 1), "id not passed");
  CHECK(FieldDouble(out, "TimeValue") == 1.25, "field data TimeValue not passed");
  CHECK(FieldDouble(out, "SPHNeighborsRadius") == r, "radius %g", FieldDouble(out, "SPHNeighborsRadius"));
  CHECK(FieldString(out, "SPHNeighborsBackend") == "cpu", "backend '%s'",
    FieldString(out, "SPHNeighborsBackend").c_str());
  CHECK(FieldDouble(out, "SPHNeighborsSearchSeconds") >= 0.0, "no search time");
  CHECK(f->GetPairCount() == static_cast<vtkIdType>(ref.pairs.size()), "pair count");
  CHECK(ref.counts[0] >= 1 && ref.pairs.size() > 1000, "degenerate test cloud");
  std::printf("double: %lld points, %zu pairs, search %.6f s, filter %.6f s\n",
    static_cast<long long>(n), ref.pairs.size(), f->GetSearchSeconds(), f->GetFilterSeconds());

  // 2. Counts only.
  f->GenerateLinesOff();
  f->Update();
  out = f->GetOutput();
  CompareCounts(out, ref, "counts only");
  CHECK(out->GetNumberOfLines() == 0, "%lld lines with GenerateLines off",
    static_cast<long long>(out->GetNumberOfLines()));
  f->GenerateLinesOn();

  // 3. Float unstructured grid.
  vtkSmartPointer<vtkPoints> fpts = Cloud(9, 8, 7, 0.05, 0.3, VTK_FLOAT);
  const Reference fref = BruteForce(fpts, r);
  vtkNew<vtkUnstructuredGrid> ug;
  ug->SetPoints(fpts);
  vtkNew<vtkSPHNeighbors> fu;
  fu->SetInputData(ug);
  fu->SetRadius(r);
  fu->Update();
  CompareCounts(fu->GetOutput(), fref, "float grid");
  CompareLines(fu->GetOutput(), fref, "float grid");
  CHECK(fu->GetOutput()->GetPoints() == fpts.GetPointer(), "float points not shared");

  // 4. Multiblock: pd split in two blocks; both carry "velocity", only the
  // first carries "id".
  const vtkIdType half = n / 2;
  vtkNew<vtkPolyData> b0, b1;
  vtkNew<vtkPoints> p0, p1;
  vtkNew<vtkFloatArray> v0, v1;
  vtkNew<vtkIntArray> i0;
  for (vtkFloatArray* a : { v0.GetPointer(), v1.GetPointer() })
  {
    a->SetName("velocity");
    a->SetNumberOfComponents(3);
  }
  i0->SetName("id");
  for (vtkIdType i = 0; i < n; ++i)
  {
    (i < half ? p0 : p1)->InsertNextPoint(pts->GetPoint(i));
    (i < half ? v0 : v1)->InsertNextTuple(vel->GetTuple3(i));
    if (i < half)
    {
      i0->InsertNextValue(static_cast<int>(i));
    }
  }
  b0->SetPoints(p0);
  b0->GetPointData()->AddArray(v0);
  b0->GetPointData()->AddArray(i0);
  b1->SetPoints(p1);
  b1->GetPointData()->AddArray(v1);
  vtkNew<vtkMultiBlockDataSet> mb;
  mb->SetNumberOfBlocks(3);
  mb->SetBlock(0, b0);
  mb->SetBlock(2, b1); // block 1 stays empty
  vtkNew<vtkSPHNeighbors> fm;
  fm->SetInputData(mb);
  fm->SetRadius(r);
  fm->Update();
  out = fm->GetOutput();
  CHECK(out->GetNumberOfPoints() == n, "multiblock: %lld points",
    static_cast<long long>(out->GetNumberOfPoints()));
  CompareCounts(out, ref, "multiblock");
  CompareLines(out, ref, "multiblock");
  vtkDataArray* mv = out->GetPointData()->GetArray("velocity");
  CHECK(mv && mv->GetNumberOfTuples() == n && mv->GetTuple3(n - 1)[0] == n - 1.0,
    "multiblock: velocity not appended");
  CHECK(out->GetPointData()->GetArray("id") == nullptr, "multiblock: one-block array passed");

  // 5. Radius 0 and an "h" array (varying; max 0.045 -> radius 0.09).
  vtkNew<vtkFloatArray> h;
  h->SetName("h");
  h->SetNumberOfTuples(n);
  for (vtkIdType i = 0; i < n; ++i)
  {
    h->SetValue(i, i == n / 3 ? 0.045f : 0.03f);
  }
  vtkNew<vtkPolyData> ph;
  ph->ShallowCopy(pd);
  ph->GetPointData()->AddArray(h);
  vtkNew<vtkSPHNeighbors> fh;
  fh->SetInputData(ph);
  fh->Update();
  const double rh = 2.0 * static_cast<double>(0.045f);
  CHECK(fh->GetUsedRadius() == rh, "h: radius %.17g, expected %.17g", fh->GetUsedRadius(), rh);
  CHECK(FieldString(fh->GetOutput(), "SPHNeighborsRadiusSource").find("max(h)") != std::string::npos,
    "h: source '%s'", FieldString(fh->GetOutput(), "SPHNeighborsRadiusSource").c_str());
  CompareCounts(fh->GetOutput(), BruteForce(pts, rh), "radius from h");
  fh->SetSupportFactor(3.0);
  fh->Update();
  CHECK(fh->GetUsedRadius() == 3.0 * static_cast<double>(0.045f), "SupportFactor 3: %g",
    fh->GetUsedRadius());
  // An explicit Radius wins over h.
  fh->SetRadius(0.07);
  fh->Update();
  CHECK(fh->GetUsedRadius() == 0.07, "explicit radius %g", fh->GetUsedRadius());

  // 6. Radius 0, no h: a plain lattice of spacing 0.05 gives 2 x 0.05.
  vtkSmartPointer<vtkPoints> lattice = Cloud(10, 10, 10, 0.05, 0.0, VTK_DOUBLE);
  vtkNew<vtkPolyData> pl;
  pl->SetPoints(lattice);
  vtkNew<vtkSPHNeighbors> fl;
  fl->SetInputData(pl);
  fl->Update();
  CHECK(std::fabs(fl->GetUsedRadius() - 0.1) < 1e-9, "spacing: radius %.17g", fl->GetUsedRadius());
  CHECK(FieldString(fl->GetOutput(), "SPHNeighborsRadiusSource").find("median") != std::string::npos,
    "spacing: source '%s'", FieldString(fl->GetOutput(), "SPHNeighborsRadiusSource").c_str());
  CompareCounts(fl->GetOutput(), BruteForce(lattice, fl->GetUsedRadius()), "radius from spacing");

  // 6b. Every particle sampled: exactly 2 x the median nearest-neighbour
  // distance (coincident particles ignored) of the jittered cloud.
  {
    std::vector<double> nn(static_cast<size_t>(n), std::numeric_limits<double>::infinity());
    double x[3], y[3];
    for (vtkIdType i = 0; i < n; ++i)
    {
      pts->GetPoint(i, x);
      for (vtkIdType j = 0; j < n; ++j)
      {
        pts->GetPoint(j, y);
        const double dx = x[0] - y[0], dy = x[1] - y[1], dz = x[2] - y[2];
        const double d2 = dx * dx + dy * dy + dz * dz;
        if (j != i && d2 > 0.0 && d2 < nn[static_cast<size_t>(i)])
        {
          nn[static_cast<size_t>(i)] = d2;
        }
      }
    }
    std::nth_element(nn.begin(), nn.begin() + n / 2, nn.end());
    const double expected = 2.0 * std::sqrt(nn[static_cast<size_t>(n / 2)]);
    vtkNew<vtkSPHNeighbors> fs;
    fs->SetInputData(pd);
    fs->SetSpacingSampleSize(static_cast<int>(n));
    fs->Update();
    CHECK(fs->GetUsedRadius() == expected, "all sampled: radius %.17g, exact %.17g",
      fs->GetUsedRadius(), expected);
  }
  // 6c. All particles at one place: no spacing, an error.
  {
    vtkNew<vtkPoints> same;
    for (int i = 0; i < 10; ++i)
    {
      same->InsertNextPoint(0.5, 0.5, 0.5);
    }
    vtkNew<vtkPolyData> ps;
    ps->SetPoints(same);
    vtkNew<vtkSPHNeighbors> fs;
    vtkNew<ErrorCatcher> errors, executive;
    fs->AddObserver(vtkCommand::ErrorEvent, errors);
    fs->GetExecutive()->AddObserver(vtkCommand::ErrorEvent, executive);
    fs->SetInputData(ps);
    fs->Update();
    CHECK(errors->Count == 1 && errors->Message.find("coincides") != std::string::npos,
      "coincident: %d errors, '%s'", errors->Count, errors->Message.c_str());
    // With a radius they are all neighbours of each other.
    fs->SetRadius(0.1);
    fs->Update();
    vtkDataArray* c = Counts(fs->GetOutput());
    CHECK(c && c->GetTuple1(3) == 9.0 && fs->GetOutput()->GetNumberOfLines() == 45,
      "coincident with radius: count %g, %lld lines", c ? c->GetTuple1(3) : -1.0,
      static_cast<long long>(fs->GetOutput()->GetNumberOfLines()));
  }

  // 6d. Empty input, an empty multiblock and a single particle: no error,
  // NeighborCount of the right length, no lines.
  {
    vtkNew<vtkPolyData> empty;
    vtkNew<vtkMultiBlockDataSet> emptyBlocks;
    emptyBlocks->SetNumberOfBlocks(2);
    vtkNew<vtkPoints> one;
    one->InsertNextPoint(1, 2, 3);
    vtkNew<vtkPolyData> single;
    single->SetPoints(one);
    vtkDataObject* inputs[] = { empty, emptyBlocks, single };
    for (vtkDataObject* in : inputs)
    {
      for (double radius : { 0.0, 0.1 })
      {
        vtkNew<vtkSPHNeighbors> fe;
        vtkNew<ErrorCatcher> errors, executive;
        fe->AddObserver(vtkCommand::ErrorEvent, errors);
        fe->GetExecutive()->AddObserver(vtkCommand::ErrorEvent, executive);
        fe->SetInputData(in);
        fe->SetRadius(radius);
        fe->Update();
        const vtkIdType expected = in == single.GetPointer() ? 1 : 0;
        vtkDataArray* c = Counts(fe->GetOutput());
        CHECK(errors->Count == 0, "%s (radius %g): error '%s'", in->GetClassName(), radius,
          errors->Message.c_str());
        CHECK(c && c->GetNumberOfTuples() == expected && (expected == 0 || c->GetTuple1(0) == 0),
          "%s (radius %g): NeighborCount", in->GetClassName(), radius);
        CHECK(fe->GetOutput()->GetNumberOfPoints() == expected &&
            fe->GetOutput()->GetNumberOfLines() == 0,
          "%s (radius %g): %lld points, %lld lines", in->GetClassName(), radius,
          static_cast<long long>(fe->GetOutput()->GetNumberOfPoints()),
          static_cast<long long>(fe->GetOutput()->GetNumberOfLines()));
      }
    }
  }

  // 7. Errors: NaN position (explicit and automatic radius), image block.
  vtkNew<vtkPoints> bad;
  bad->DeepCopy(pts);
  bad->SetPoint(42, 0.1, std::nan(""), 0.2);
  vtkNew<vtkPolyData> pbad;
  pbad->SetPoints(bad);
  for (double radius : { r, 0.0 })
  {
    vtkNew<vtkSPHNeighbors> fe;
    vtkNew<ErrorCatcher> errors, executive;
    fe->AddObserver(vtkCommand::ErrorEvent, errors);
    fe->GetExecutive()->AddObserver(vtkCommand::ErrorEvent, executive);
    fe->SetInputData(pbad);
    fe->SetRadius(radius);
    CHECK(fe->GetExecutive()->Update() == 0, "NaN (radius %g): Update() succeeded", radius);
    CHECK(errors->Count == 1, "NaN (radius %g): %d errors", radius, errors->Count);
    CHECK(errors->Message.find("positions[42]") != std::string::npos &&
        errors->Message.find("NaN") != std::string::npos,
      "NaN (radius %g): message '%s' does not name the particle", radius, errors->Message.c_str());
    CHECK(fe->GetOutput()->GetNumberOfPoints() == 0, "NaN: output not empty");
    std::printf("expected error (NaN, radius %g): %s\n", radius, errors->Message.c_str());
  }
  {
    vtkNew<vtkImageData> img;
    img->SetDimensions(3, 3, 3);
    vtkNew<vtkMultiBlockDataSet> mbi;
    mbi->SetNumberOfBlocks(2);
    mbi->SetBlock(0, b0);
    mbi->SetBlock(1, img);
    vtkNew<vtkSPHNeighbors> fe;
    vtkNew<ErrorCatcher> errors, executive;
    fe->AddObserver(vtkCommand::ErrorEvent, errors);
    fe->GetExecutive()->AddObserver(vtkCommand::ErrorEvent, executive);
    fe->SetInputData(mbi);
    fe->SetRadius(r);
    fe->Update();
    CHECK(errors->Count == 1 && errors->Message.find("vtkImageData") != std::string::npos,
      "image block: %d errors, '%s'", errors->Count, errors->Message.c_str());
    CHECK(fe->GetOutput()->GetNumberOfPoints() == 0, "image block: output not empty");
    std::printf("expected error (image block): %s\n", errors->Message.c_str());
  }

  // 7b. Progress: from 0 to 1, never backwards, through the search phases.
  {
    vtkNew<vtkSPHNeighbors> fp;
    vtkNew<ProgressLog> log;
    fp->AddObserver(vtkCommand::ProgressEvent, log);
    fp->SetInputData(pd);
    fp->SetRadius(r);
    fp->Update();
    const std::vector<double>& v = log->Values;
    bool monotone = true;
    for (size_t i = 1; i < v.size(); ++i)
    {
      monotone = monotone && v[i] >= v[i - 1];
    }
    CHECK(v.size() >= 6 && v.front() == 0.0 && v.back() == 1.0 && monotone,
      "progress: %zu updates, first %g, last %g, monotone %d", v.size(), v.empty() ? -1 : v.front(),
      v.empty() ? -1 : v.back(), monotone ? 1 : 0);
  }

  // 8. Abort during the search, then a normal run.
  {
    vtkNew<vtkSPHNeighbors> fa;
    vtkNew<Aborter> aborter;
    fa->AddObserver(vtkCommand::ProgressEvent, aborter);
    fa->SetInputData(pd);
    fa->SetRadius(r);
    fa->Update();
    CHECK(fa->GetOutput()->GetNumberOfPoints() == 0 && fa->GetOutput()->GetNumberOfLines() == 0,
      "abort: output has %lld points", static_cast<long long>(fa->GetOutput()->GetNumberOfPoints()));
    aborter->Armed = false;
    fa->SetAbortExecute(0);
    fa->Modified();
    fa->Update();
    CompareCounts(fa->GetOutput(), ref, "after abort");
  }

  // 9. An output outlives the filter's next run and the filter itself: its
  // line connectivity may be the library's pair block, adopted without copy.
  {
    vtkNew<vtkPolyData> kept;
    {
      vtkNew<vtkSPHNeighbors> fk;
      fk->SetInputData(pd);
      fk->SetRadius(r);
      fk->Update();
      kept->ShallowCopy(fk->GetOutput());
      fk->SetRadius(0.7 * r);
      fk->Update();
      CompareLines(fk->GetOutput(), BruteForce(pts, 0.7 * r), "rerun at 0.7 r");
      CompareLines(kept, ref, "kept output after a rerun");
    }
    CompareLines(kept, ref, "kept output after the filter is deleted");
  }

  // 10. The GLSL backend, when compiled in: the same exact answer, or a
  // clear "unavailable" error where no EGL display exists.
  if (sphnb_backend_compiled(SPHNB_BACKEND_GLSL))
  {
    vtkNew<vtkSPHNeighbors> fg;
    vtkNew<ErrorCatcher> errors, executive;
    fg->AddObserver(vtkCommand::ErrorEvent, errors);
    fg->GetExecutive()->AddObserver(vtkCommand::ErrorEvent, executive);
    fg->SetInputData(pd);
    fg->SetRadius(r);
    fg->SetBackendToGLSL();
    fg->Update();
    if (errors->Count && errors->Message.find("SPHNB_ERR_BACKEND_UNAVAILABLE") != std::string::npos)
    {
      std::printf("GLSL backend not usable here (checked the message): %s\n",
        errors->Message.c_str());
    }
    else
    {
      CHECK(errors->Count == 0, "GLSL: %s", errors->Message.c_str());
      CHECK(std::string(fg->GetUsedBackend()) == "glsl", "GLSL: backend '%s'", fg->GetUsedBackend());
      CompareCounts(fg->GetOutput(), ref, "GLSL");
      CompareLines(fg->GetOutput(), ref, "GLSL");
      std::printf("GLSL backend: %lld pairs, search %.4f s\n",
        static_cast<long long>(fg->GetPairCount()), fg->GetSearchSeconds());
    }
  }
  else
  {
    std::printf("GLSL backend not compiled into sphnb: GLSL case skipped\n");
  }
  // Sets with an inactive combination on an explicit GLSL backend: the
  // library takes them on the GPU too, with the CPU's counts and lines.
  {
    vtkNew<vtkIntArray> half;
    half->SetName("Mk");
    for (vtkIdType i = 0; i < n; ++i)
    {
      half->InsertNextValue(i < n / 2 ? 1 : 2);
    }
    vtkNew<vtkPolyData> ps;
    ps->ShallowCopy(pd);
    ps->GetPointData()->AddArray(half);
    auto sortedLines = [](vtkPolyData* out) {
      std::vector<std::pair<vtkIdType, vtkIdType>> v;
      vtkNew<vtkIdList> ids;
      for (vtkIdType k = 0; k < out->GetLines()->GetNumberOfCells(); ++k)
      {
        out->GetLines()->GetCellAtId(k, ids);
        v.emplace_back(ids->GetId(0), ids->GetId(1));
      }
      std::sort(v.begin(), v.end());
      return v;
    };
    vtkSmartPointer<vtkPolyData> outs[2];
    for (int b = 0; b < 2; ++b)
    {
      vtkNew<vtkSPHNeighbors> fg;
      vtkNew<ErrorCatcher> errors, executive;
      fg->AddObserver(vtkCommand::ErrorEvent, errors);
      fg->GetExecutive()->AddObserver(vtkCommand::ErrorEvent, executive);
      fg->SetInputData(ps);
      fg->SetRadius(r);
      fg->SetPointSetsToArray();
      fg->SetActivePairs("1:*");
      if (b == 0)
        fg->SetBackendToGLSL();
      else
        fg->SetBackendToCPU();
      fg->Update();
      CHECK(errors->Count == 0, "sets on %s: %d errors, '%s'", b ? "CPU" : "GLSL", errors->Count,
        errors->Message.c_str());
      outs[b] = fg->GetOutput();
    }
    CHECK(FieldString(outs[0], "SPHNeighborsBackend") == "glsl", "sets on GLSL: backend %s",
      FieldString(outs[0], "SPHNeighborsBackend").c_str());
    vtkDataArray* cg = outs[0]->GetPointData()->GetArray("NeighborCount");
    vtkDataArray* cc = outs[1]->GetPointData()->GetArray("NeighborCount");
    int bad = 0;
    for (vtkIdType i = 0; cg && cc && i < n; ++i)
    {
      bad += cg->GetTuple1(i) != cc->GetTuple1(i);
    }
    CHECK(cg && cc && bad == 0, "sets on GLSL: %d counts differ from the CPU's", bad);
    CHECK(outs[1]->GetNumberOfLines() > 0 && sortedLines(outs[0]) == sortedLines(outs[1]),
      "sets on GLSL: lines differ from the CPU's (%lld vs %lld)",
      static_cast<long long>(outs[0]->GetNumberOfLines()),
      static_cast<long long>(outs[1]->GetNumberOfLines()));
    std::printf("sets on GLSL: %lld lines, as on the CPU\n",
      static_cast<long long>(outs[0]->GetNumberOfLines()));
  }

  // 11. Point sets. The reference applies the rules of sphnb_search_sets():
  // i counts j when (set i, set j) is active and both are unmasked; a pair
  // is a line when it is active in either direction.
  {
    // 11a. A multiblock "fluid" + "tank boundary": One set per block, Auto
    // turns boundary -> boundary off (the block name says "bound").
    const vtkIdType half = n / 2;
    vtkNew<vtkPoints> pf, pb;
    for (vtkIdType i = 0; i < n; ++i)
    {
      (i < half ? pf : pb)->InsertNextPoint(pts->GetPoint(i));
    }
    vtkNew<vtkPolyData> fluid, bound;
    fluid->SetPoints(pf);
    bound->SetPoints(pb);
    vtkNew<vtkMultiBlockDataSet> group;
    group->SetNumberOfBlocks(2);
    group->SetBlock(0, fluid);
    group->SetBlock(1, bound);
    group->GetMetaData(0u)->Set(vtkCompositeDataSet::NAME(), "fluid");
    group->GetMetaData(1u)->Set(vtkCompositeDataSet::NAME(), "tank boundary");
    std::vector<int> setOf(static_cast<size_t>(n));
    for (vtkIdType i = 0; i < n; ++i)
    {
      setOf[static_cast<size_t>(i)] = i < half ? 0 : 1;
    }
    const Reference autoRef = BruteForceSets(pts, r, setOf, 2, { 1, 1, 1, 0 }, {});
    vtkNew<vtkSPHNeighbors> fs;
    fs->SetInputData(group);
    fs->SetRadius(r);
    fs->SetPointSetsToBlocks();
    fs->Update();
    out = fs->GetOutput();
    CompareCounts(out, autoRef, "blocks, auto");
    CompareLines(out, autoRef, "blocks, auto");
    CHECK(fs->GetUsedActivePairs() == std::vector<int>({ 0, 0, 0, 1, 1, 0 }),
      "blocks, auto: active pairs %s", PairsText(fs->GetUsedActivePairs()).c_str());
    vtkDataArray* ps = out->GetPointData()->GetArray("PointSet");
    CHECK(ps && ps->GetTuple1(0) == 0 && ps->GetTuple1(n - 1) == 1, "blocks: PointSet array");
    CHECK(out->GetPointData()->GetScalars() == Counts(out), "blocks: NeighborCount not active");
    CHECK(FieldString(out, "SPHNeighborsPointSetsSummary").find("boundary: block name") !=
        std::string::npos,
      "blocks: summary '%s'", FieldString(out, "SPHNeighborsPointSetsSummary").c_str());
    vtkDataArray* fa = out->GetFieldData()->GetArray("SPHNeighborsActivePairs");
    CHECK(fa && fa->GetNumberOfTuples() == 3 && fa->GetNumberOfComponents() == 2 &&
        fa->GetComponent(2, 0) == 1 && fa->GetComponent(2, 1) == 0,
      "blocks: SPHNeighborsActivePairs field");
    long long bb = 0;
    for (vtkIdType i = half; i < n; ++i)
    {
      bb += autoRef.counts[static_cast<size_t>(i)];
    }
    CHECK(bb > 0 && bb < static_cast<long long>(ref.pairs.size()), "degenerate split");
    std::printf("blocks, auto: %zu pairs (all: %zu), boundary counts %lld\n", autoRef.pairs.size(),
      ref.pairs.size(), bb);
    // "All" is the plain search; an explicit table; fluid -> boundary only.
    fs->SetActivePairs("All");
    fs->Update();
    CompareCounts(fs->GetOutput(), ref, "blocks, All");
    CompareLines(fs->GetOutput(), ref, "blocks, All");
    fs->SetActivePairs("0:1");
    fs->Update();
    const Reference oneWay = BruteForceSets(pts, r, setOf, 2, { 0, 1, 0, 0 }, {});
    CompareCounts(fs->GetOutput(), oneWay, "blocks, 0:1");
    CompareLines(fs->GetOutput(), oneWay, "blocks, 0:1");

    // 11b. Two inputs, no names: a DualSPHysics-like Type array (3 fluid,
    // 0 / 1 boundary) marks the boundary.
    vtkNew<vtkUnsignedCharArray> tf, tb;
    tf->SetName("Type");
    tb->SetName("Type");
    for (vtkIdType i = 0; i < n; ++i)
    {
      (i < half ? tf : tb)->InsertNextValue(i < half ? 3 : static_cast<unsigned char>(i % 2));
    }
    fluid->GetPointData()->AddArray(tf);
    bound->GetPointData()->AddArray(tb);
    vtkNew<vtkSPHNeighbors> f2;
    f2->AddInputData(fluid);
    f2->AddInputData(bound);
    f2->SetRadius(r);
    f2->SetPointSetsToBlocks();
    f2->Update();
    CompareCounts(f2->GetOutput(), autoRef, "two inputs, Type");
    CompareLines(f2->GetOutput(), autoRef, "two inputs, Type");
    CHECK(FieldString(f2->GetOutput(), "SPHNeighborsPointSetsSummary").find("Type 0/1") !=
        std::string::npos,
      "two inputs: summary '%s'", FieldString(f2->GetOutput(), "SPHNeighborsPointSetsSummary").c_str());
    // The same by the Type array of the appended points (sets 3, 0, 1).
    f2->SetPointSetsToArray();
    f2->Update();
    CompareCounts(f2->GetOutput(), autoRef, "two inputs, Type as set ids");
    CompareLines(f2->GetOutput(), autoRef, "two inputs, Type as set ids");
    CHECK(f2->GetUsedSetIds() == std::vector<int>({ 3, 0, 1 }), "Type set ids %s",
      PairsText(f2->GetUsedSetIds()).c_str());
    vtkDataArray* ps2 = f2->GetOutput()->GetPointData()->GetArray("PointSet");
    CHECK(ps2 && ps2->GetTuple1(0) == 3 && ps2->GetTuple1(n - 1) == (n - 1) % 2,
      "Type: PointSet values");
    // All as one set keeps today's behaviour: every pair.
    f2->SetPointSetsToAll();
    f2->Update();
    CompareCounts(f2->GetOutput(), ref, "two inputs, all as one set");
    CHECK(f2->GetOutput()->GetPointData()->GetArray("PointSet") == nullptr,
      "all as one set: PointSet added");

    // 11c. One input, a set-id array whose values interleave (regrouped for
    // the library, answers mapped back), a table with *, and a mask.
    vtkNew<vtkIntArray> sid;
    sid->SetName("Mk");
    vtkNew<vtkFloatArray> mask;
    mask->SetName("active");
    std::vector<int> setOf3(static_cast<size_t>(n));
    std::vector<uint8_t> maskRef(static_cast<size_t>(n));
    const int values[3] = { 7, 5, 9 };
    for (vtkIdType i = 0; i < n; ++i)
    {
      const int k = static_cast<int>((i * 7) % 3);
      setOf3[static_cast<size_t>(i)] = k;
      sid->InsertNextValue(values[k]);
      maskRef[static_cast<size_t>(i)] = i % 5 == 2 ? 0 : 1;
      mask->InsertNextValue(i % 5 == 2 ? 0.0f : 0.5f);
    }
    vtkNew<vtkPolyData> pm;
    pm->ShallowCopy(pd);
    pm->GetPointData()->AddArray(sid);
    pm->GetPointData()->AddArray(mask);
    vtkNew<vtkSPHNeighbors> f3;
    f3->SetInputData(pm);
    f3->SetRadius(r);
    f3->SetPointSetsToArray();
    f3->SetSetIdArray("Mk");
    f3->SetActivePairs("5:7; 9:*");
    f3->Update();
    // Sets in order of first appearance: 7 (index 0), 5 (1), 9 (2).
    const std::vector<uint8_t> table = { 0, 0, 0, 1, 0, 0, 1, 1, 1 };
    const Reference setRef = BruteForceSets(pts, r, setOf3, 3, table, {});
    CompareCounts(f3->GetOutput(), setRef, "set-id array");
    CompareLines(f3->GetOutput(), setRef, "set-id array");
    CHECK(f3->GetUsedSetIds() == std::vector<int>({ 7, 5, 9 }), "set ids %s",
      PairsText(f3->GetUsedSetIds()).c_str());
    CHECK(f3->GetOutput()->GetPoints() == pts.GetPointer(), "set-id array: points not shared");
    f3->SetMaskArray("active");
    f3->Update();
    const Reference maskedRef = BruteForceSets(pts, r, setOf3, 3, table, maskRef);
    CompareCounts(f3->GetOutput(), maskedRef, "set-id array + mask");
    CompareLines(f3->GetOutput(), maskedRef, "set-id array + mask");
    CHECK(maskedRef.counts[2] == 0 && maskedRef.pairs.size() < setRef.pairs.size(),
      "degenerate mask");
    std::printf("set-id array: %zu pairs, with mask %zu\n", setRef.pairs.size(),
      maskedRef.pairs.size());
    // A mask alone (one set).
    vtkNew<vtkSPHNeighbors> f4;
    f4->SetInputData(pm);
    f4->SetRadius(r);
    f4->SetMaskArray("active");
    f4->Update();
    const Reference maskOnly =
      BruteForceSets(pts, r, std::vector<int>(static_cast<size_t>(n), 0), 1, { 1 }, maskRef);
    CompareCounts(f4->GetOutput(), maskOnly, "mask alone");
    CompareLines(f4->GetOutput(), maskOnly, "mask alone");

    // 11d. Errors a user can act on: unreadable ActivePairs, a non-integer
    // set-id array, too many sets, a missing mask array. Unknown ids warn.
    struct BadCase
    {
      const char* setIds;
      const char* active;
      const char* maskName;
      const char* expect;
    };
    const BadCase bad[] = { { "Mk", "0-1", nullptr, "ActivePairs '0-1'" },
      { "active", "Auto", nullptr, "set ids must be integers" },
      { "id", "Auto", nullptr, "more than 32 distinct values" },
      { "Mk", "Auto", "nothere", "MaskArray 'nothere'" } };
    for (const BadCase& b : bad)
    {
      vtkNew<vtkSPHNeighbors> fe;
      vtkNew<ErrorCatcher> errors, executive;
      fe->AddObserver(vtkCommand::ErrorEvent, errors);
      fe->GetExecutive()->AddObserver(vtkCommand::ErrorEvent, executive);
      fe->SetInputData(pm);
      fe->SetRadius(r);
      fe->SetPointSetsToArray();
      fe->SetSetIdArray(b.setIds);
      fe->SetActivePairs(b.active);
      fe->SetMaskArray(b.maskName);
      fe->Update();
      CHECK(errors->Count == 1 && errors->Message.find(b.expect) != std::string::npos,
        "expected error '%s': %d errors, '%s'", b.expect, errors->Count, errors->Message.c_str());
      CHECK(fe->GetOutput()->GetNumberOfPoints() == 0, "error '%s': output not empty", b.expect);
    }
    vtkNew<vtkSPHNeighbors> fw;
    vtkNew<ErrorCatcher> warnings;
    fw->AddObserver(vtkCommand::WarningEvent, warnings);
    fw->SetInputData(pm);
    fw->SetRadius(r);
    fw->SetPointSetsToArray();
    fw->SetActivePairs("5:7, 9:*, 4:5");
    fw->Update(); // Auto finds "Mk"
    CompareCounts(fw->GetOutput(), setRef, "unknown id ignored");
    CHECK(warnings->Count == 1 && warnings->Message.find("no set 4") != std::string::npos,
      "unknown id: %d warnings, '%s'", warnings->Count, warnings->Message.c_str());
  }

  // PrintSelf prints every member without crashing.
  std::ostringstream os;
  f->Print(os);
  CHECK(os.str().find("SupportFactor") != std::string::npos, "PrintSelf");
  for (const char* member : { "PointSets", "SetIdArray", "ActivePairs", "MaskArray", "UsedActivePairs" })
  {
    CHECK(os.str().find(member) != std::string::npos, "PrintSelf lacks %s", member);
  }

  if (failures)
  {
    std::fprintf(stderr, "%d check(s) failed\n", failures);
    return EXIT_FAILURE;
  }
  std::printf("TestSPHNeighbors: all checks passed\n");
  return EXIT_SUCCESS;
}
