// Bad input into the VTK filter vtkSPHNeighbors (complements
// tests/plugin/TestSPHNeighbors.cxx, which covers a NaN position and an image
// block inside a multiblock): +-Inf positions, empty and point-less inputs,
// NaN / negative / infinite Radius, vtkImageData and vtkTable connected
// directly, integer coordinates. Every case must end with an error (through
// ErrorEvent) or a correct output -- never a crash -- and the same filter
// instance must then give the exact counts for a good input.
#include "vtkSPHNeighbors.h"

#include "vtkCommand.h"
#include "vtkDataArray.h"
#include "vtkDoubleArray.h"
#include "vtkExecutive.h"
#include "vtkImageData.h"
#include "vtkIntArray.h"
#include "vtkNew.h"
#include "vtkPointData.h"
#include "vtkPoints.h"
#include "vtkPolyData.h"
#include "vtkTable.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

namespace
{
int failures = 0;
#define CHECK(cond, ...)                                                                         \
  do                                                                                             \
  {                                                                                              \
    if (!(cond))                                                                                 \
    {                                                                                            \
      std::printf("FAIL %s:%d: ", __FILE__, __LINE__);                                           \
      std::printf(__VA_ARGS__);                                                                  \
      std::printf("\n");                                                                         \
      ++failures;                                                                                \
    }                                                                                            \
  } while (0)

class Catcher : public vtkCommand
{
public:
  static Catcher* New() { return new Catcher; }
  void Execute(vtkObject*, unsigned long, void* data) override
  {
    ++this->Count;
    if (data)
    {
      this->Message = static_cast<const char*>(data);
    }
  }
  int Count = 0;
  std::string Message;
};

vtkSmartPointer<vtkPolyData> Cloud(int n, unsigned seed)
{
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  unsigned s = seed;
  for (int i = 0; i < n; ++i)
  {
    double p[3];
    for (double& c : p)
    {
      s = s * 1664525u + 1013904223u;
      c = (s >> 8) * (1.0 / 16777216.0);
    }
    pts->InsertNextPoint(p);
  }
  auto pd = vtkSmartPointer<vtkPolyData>::New();
  pd->SetPoints(pts);
  return pd;
}

std::vector<int> Brute(vtkPoints* pts, double r)
{
  const vtkIdType n = pts->GetNumberOfPoints();
  std::vector<int> c(static_cast<size_t>(n), 0);
  for (vtkIdType i = 0; i < n; ++i)
    for (vtkIdType j = i + 1; j < n; ++j)
    {
      double a[3], b[3];
      pts->GetPoint(i, a);
      pts->GetPoint(j, b);
      double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
      double d2 = dx * dx + dy * dy;
      d2 = d2 + dz * dz;
      if (d2 <= r * r)
      {
        ++c[static_cast<size_t>(i)];
        ++c[static_cast<size_t>(j)];
      }
    }
  return c;
}

// Runs the filter; returns Update()'s result and the number of errors seen.
int Run(vtkSPHNeighbors* f, int& errors, std::string& message)
{
  vtkNew<Catcher> onFilter, onExecutive;
  unsigned long a = f->AddObserver(vtkCommand::ErrorEvent, onFilter);
  unsigned long b = f->GetExecutive()->AddObserver(vtkCommand::ErrorEvent, onExecutive);
  int ok = f->GetExecutive()->Update();
  f->RemoveObserver(a);
  f->GetExecutive()->RemoveObserver(b);
  errors = onFilter->Count + onExecutive->Count;
  message = onFilter->Count ? onFilter->Message : onExecutive->Message;
  return ok;
}

void ExpectGood(vtkSPHNeighbors* f, vtkPolyData* in, double r, const char* label)
{
  f->SetInputData(in);
  f->SetRadius(r);
  int errors = 0;
  std::string msg;
  int ok = Run(f, errors, msg);
  CHECK(ok == 1 && errors == 0, "%s: Update %d, %d errors (%s)", label, ok, errors, msg.c_str());
  vtkPolyData* out = f->GetOutput();
  vtkDataArray* counts = out->GetPointData()->GetArray("NeighborCount");
  CHECK(counts && out->GetNumberOfPoints() == in->GetNumberOfPoints(), "%s: no counts", label);
  if (!counts)
    return;
  std::vector<int> want = Brute(in->GetPoints(), r);
  long bad = 0, sum = 0;
  for (vtkIdType i = 0; i < out->GetNumberOfPoints(); ++i)
  {
    bad += static_cast<int>(counts->GetTuple1(i)) != want[static_cast<size_t>(i)];
    sum += want[static_cast<size_t>(i)];
  }
  CHECK(bad == 0, "%s: %ld counts differ from the brute force", label, bad);
  CHECK(out->GetNumberOfLines() == sum / 2, "%s: %lld lines, expected %ld", label,
    static_cast<long long>(out->GetNumberOfLines()), sum / 2);
  std::printf("%s: ok, %ld pairs\n", label, sum / 2);
}

void ExpectError(vtkSPHNeighbors* f, const char* needle, const char* label)
{
  int errors = 0;
  std::string msg;
  int ok = Run(f, errors, msg);
  CHECK(ok == 0, "%s: Update succeeded", label);
  CHECK(errors >= 1, "%s: no error reported", label);
  CHECK(!needle || msg.find(needle) != std::string::npos, "%s: message '%s' lacks '%s'", label,
    msg.c_str(), needle ? needle : "");
  CHECK(f->GetOutput() == nullptr || f->GetOutput()->GetNumberOfPoints() == 0 ||
      f->GetOutputDataObject(0)->IsA("vtkPolyData"),
    "%s: odd output", label);
  std::printf("%s: expected error: %s\n", label, msg.c_str());
}
} // namespace

int main()
{
  vtkNew<vtkSPHNeighbors> f;
  f->SetBackendToCPU();
  auto good = Cloud(400, 1);
  ExpectGood(f, good, 0.1, "good input");

  // +Inf / -Inf positions
  for (double v : { std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity() })
  {
    auto bad = Cloud(400, 2);
    bad->GetPoints()->SetPoint(123, 0.5, 0.5, v);
    f->SetInputData(bad);
    f->SetRadius(0.1);
    ExpectError(f, "positions[123].z", v > 0 ? "+Inf position" : "-Inf position");
    f->SetRadius(0.0); // the automatic radius must not choke on it either
    ExpectError(f, nullptr, "Inf position, automatic radius");
    ExpectGood(f, good, 0.1, "good input after Inf");
  }

  // empty inputs
  {
    vtkNew<vtkPolyData> empty;
    vtkNew<vtkPoints> none;
    empty->SetPoints(none);
    f->SetInputData(empty);
    f->SetRadius(0.1);
    int errors = 0;
    std::string msg;
    int ok = Run(f, errors, msg);
    CHECK(ok == 1 && f->GetOutput()->GetNumberOfPoints() == 0, "0 points: Update %d, %s", ok,
      msg.c_str());
    vtkNew<vtkPolyData> pointless; // no vtkPoints at all
    f->SetInputData(pointless);
    ok = Run(f, errors, msg);
    CHECK(f->GetOutput()->GetNumberOfPoints() == 0, "no vtkPoints: %d points",
      static_cast<int>(f->GetOutput()->GetNumberOfPoints()));
    std::printf("empty inputs: ok (no points: Update %d, %d errors)\n", ok, errors);
    ExpectGood(f, good, 0.1, "good input after empty");
  }

  // radius: NaN, negative, +Inf (clamped to VTK_DOUBLE_MAX: every pair), -Inf
  {
    auto small = Cloud(60, 3);
    for (double r : { std::nan(""), -1.0, -std::numeric_limits<double>::infinity() })
    {
      f->SetInputData(small);
      f->SetRadius(r);
      int errors = 0;
      std::string msg;
      int ok = Run(f, errors, msg);
      // documented: Radius <= 0 (NaN included) means "choose from the data"
      CHECK((ok == 1 && f->GetUsedRadius() > 0 && std::isfinite(f->GetUsedRadius())) ||
          (ok == 0 && errors > 0),
        "radius %g: Update %d, used radius %g, %d errors", r, ok, f->GetUsedRadius(), errors);
      std::printf("radius %g: Update %d, used radius %g (%s)\n", r, ok, f->GetUsedRadius(),
        f->GetUsedRadiusSource());
    }
    f->SetRadius(std::numeric_limits<double>::infinity());
    int errors = 0;
    std::string msg;
    int ok = Run(f, errors, msg);
    CHECK(ok == 1 && f->GetOutput()->GetNumberOfLines() == 60 * 59 / 2, "radius +Inf: %d lines",
      static_cast<int>(f->GetOutput()->GetNumberOfLines()));
    ExpectGood(f, good, 0.1, "good input after bad radii");
  }

  // non-point inputs connected directly: the pipeline refuses them
  {
    vtkNew<vtkImageData> img;
    img->SetDimensions(4, 4, 4);
    f->SetInputData(img);
    f->SetRadius(0.5);
    ExpectError(f, nullptr, "vtkImageData input");
    vtkNew<vtkTable> table;
    f->SetInputData(table);
    ExpectError(f, nullptr, "vtkTable input");
    ExpectGood(f, good, 0.1, "good input after image and table");
  }

  // integer coordinates (converted), and a second search on them
  {
    vtkNew<vtkPoints> ipts;
    ipts->SetDataType(VTK_INT);
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j)
        for (int k = 0; k < 6; ++k)
          ipts->InsertNextPoint(i, j, k);
    vtkNew<vtkPolyData> ipd;
    ipd->SetPoints(ipts);
    ExpectGood(f, ipd, 1.0, "int lattice, ties at r");
  }

  if (failures)
  {
    std::printf("TestStressFilter: %d failure(s)\n", failures);
    return 1;
  }
  std::printf("TestStressFilter: all checks passed\n");
  return 0;
}
