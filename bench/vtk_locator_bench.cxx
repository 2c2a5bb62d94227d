// vtk_locator_bench: the VTK peer of bench/run_benchmarks.py. VTK's
// vtkStaticPointLocator (ParaView 5.11's VTK 9.2), used the way a VTK filter
// would find every particle's neighbours: BuildLocator, then
// FindPointsWithinRadius for every point, threaded with vtkSMPTools.
//
//   vtk_locator_bench RADIUS THREADS INPUT.f32|INPUT.f64 [COUNTS_OUT PAIRS_OUT]
//
// The points keep the input's type (a vtkFloatArray for .f32). THREADS > 1
// selects vtkSMPTools' STDThread backend (Debian's default is Sequential).
// Timed: build (BuildLocator) and query (the per-point searches, collecting
// the pairs i < j in per-thread buffers, then concatenating them); pairs come
// out in the locator's order, not sorted. After the timing (and the VmHWM
// reading) the pairs are sorted by i then j and written with the counts,
// for compare_result. Prints one JSON line.
#include <vtkDoubleArray.h>
#include <vtkFloatArray.h>
#include <vtkIdList.h>
#include <vtkNew.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkSMPThreadLocal.h>
#include <vtkSMPTools.h>
#include <vtkStaticPointLocator.h>

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace
{
double Now()
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

long StatusKiB(const char* field)
{
  FILE* f = std::fopen("/proc/self/status", "r");
  if (!f)
  {
    return -1;
  }
  char line[256];
  long v = -1;
  size_t len = std::strlen(field);
  while (std::fgets(line, sizeof line, f))
  {
    if (std::strncmp(line, field, len) == 0 && line[len] == ':')
    {
      v = std::strtol(line + len + 1, nullptr, 10);
      break;
    }
  }
  std::fclose(f);
  return v;
}

// CPU seconds (user + system, all threads) and minor page faults so far.
void UsageNow(double& cpu, long& faults)
{
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  cpu = static_cast<double>(ru.ru_utime.tv_sec) + 1e-6 * static_cast<double>(ru.ru_utime.tv_usec) +
    static_cast<double>(ru.ru_stime.tv_sec) + 1e-6 * static_cast<double>(ru.ru_stime.tv_usec);
  faults = ru.ru_minflt;
}

struct Query
{
  vtkStaticPointLocator* Locator;
  vtkPoints* Points;
  double Radius;
  std::vector<uint32_t>* Counts;
  vtkSMPThreadLocal<std::vector<uint64_t>> Pairs;
  vtkSMPThreadLocal<vtkIdList*> Lists;

  void Initialize() { this->Lists.Local() = vtkIdList::New(); }

  void operator()(vtkIdType begin, vtkIdType end)
  {
    vtkIdList* ids = this->Lists.Local();
    std::vector<uint64_t>& pairs = this->Pairs.Local();
    double x[3];
    for (vtkIdType i = begin; i < end; i++)
    {
      this->Points->GetPoint(i, x);
      this->Locator->FindPointsWithinRadius(this->Radius, x, ids);
      uint32_t count = 0;
      for (vtkIdType k = 0; k < ids->GetNumberOfIds(); k++)
      {
        vtkIdType j = ids->GetId(k);
        if (j == i)
        {
          continue;
        }
        count++;
        if (j > i)
        {
          pairs.push_back((static_cast<uint64_t>(i) << 32) | static_cast<uint64_t>(j));
        }
      }
      (*this->Counts)[i] = count;
    }
  }

  void Reduce()
  {
    for (auto it = this->Lists.begin(); it != this->Lists.end(); ++it)
    {
      (*it)->Delete();
    }
  }
};
}

int main(int argc, char* argv[])
{
  if (argc != 4 && argc != 6)
  {
    std::fprintf(stderr,
      "usage: vtk_locator_bench RADIUS THREADS INPUT.f32|INPUT.f64 [COUNTS_OUT PAIRS_OUT]\n");
    return 2;
  }
  const double radius = std::atof(argv[1]);
  const int threads = std::atoi(argv[2]);
  const std::string input = argv[3];
  const bool f64 = input.size() > 4 && input.compare(input.size() - 4, 4, ".f64") == 0;
  const size_t pointBytes = f64 ? 24 : 12;

  if (threads > 1)
  {
    vtkSMPTools::SetBackend("STDThread");
  }
  vtkSMPTools::Initialize(threads > 0 ? threads : 0);

  FILE* f = std::fopen(input.c_str(), "rb");
  if (!f)
  {
    std::perror(input.c_str());
    return 1;
  }
  std::fseek(f, 0, SEEK_END);
  const long bytes = std::ftell(f);
  std::fseek(f, 0, SEEK_SET);
  const vtkIdType n = static_cast<vtkIdType>(static_cast<size_t>(bytes) / pointBytes);
  vtkNew<vtkPoints> points;
  points->SetDataType(f64 ? VTK_DOUBLE : VTK_FLOAT);
  points->SetNumberOfPoints(n);
  if (std::fread(points->GetData()->GetVoidPointer(0), pointBytes, static_cast<size_t>(n), f) !=
    static_cast<size_t>(n))
  {
    std::fprintf(stderr, "vtk_locator_bench: cannot read %s\n", input.c_str());
    return 1;
  }
  std::fclose(f);
  vtkNew<vtkPolyData> data;
  data->SetPoints(points);
  const long rssLoaded = StatusKiB("VmRSS");

  double cpu0, cpu1;
  long faults0, faults1;
  UsageNow(cpu0, faults0);
  const double t0 = Now();
  vtkNew<vtkStaticPointLocator> locator;
  locator->SetDataSet(data);
  locator->BuildLocator();
  const double t1 = Now();
  std::vector<uint32_t> counts(static_cast<size_t>(n));
  Query query;
  query.Locator = locator;
  query.Points = points;
  query.Radius = radius;
  query.Counts = &counts;
  vtkSMPTools::For(0, n, query);
  std::vector<uint64_t> pairs;
  size_t total = 0;
  for (auto it = query.Pairs.begin(); it != query.Pairs.end(); ++it)
  {
    total += it->size();
  }
  pairs.reserve(total);
  for (auto it = query.Pairs.begin(); it != query.Pairs.end(); ++it)
  {
    pairs.insert(pairs.end(), it->begin(), it->end());
    std::vector<uint64_t>().swap(*it);
  }
  const double t2 = Now();
  UsageNow(cpu1, faults1);
  const long hwm = StatusKiB("VmHWM");
  int divisions[3];
  locator->GetDivisions(divisions);
  uint32_t maxCount = 0;
  for (uint32_t c : counts)
  {
    maxCount = std::max(maxCount, c);
  }
  std::printf("{\"n\":%lld,\"radius\":%.17g,\"pairs\":%zu,\"max_count\":%u,\"threads\":%d,"
              "\"smp_backend\":\"%s\",\"smp_threads\":%d,\"points_per_bucket\":%d,"
              "\"divisions\":[%d,%d,%d],\"seconds\":%.6f,\"cpu_seconds\":%.6f,\"search_faults\":%ld,\"phases\":{\"build\":%.6f,"
              "\"query\":%.6f},\"rss_loaded_kib\":%ld,\"hwm_kib\":%ld}\n",
    static_cast<long long>(n), radius, pairs.size(), maxCount, threads,
    vtkSMPTools::GetBackend(), vtkSMPTools::GetEstimatedNumberOfThreads(),
    locator->GetNumberOfPointsPerBucket(), divisions[0], divisions[1], divisions[2], t2 - t0,
    cpu1 - cpu0, faults1 - faults0,
    t1 - t0, t2 - t1, rssLoaded, hwm);
  std::fflush(stdout);
  if (argc == 6)
  {
    std::sort(pairs.begin(), pairs.end());
    FILE* c = std::fopen(argv[4], "wb");
    FILE* p = std::fopen(argv[5], "wb");
    if (!c || !p)
    {
      std::fprintf(stderr, "vtk_locator_bench: cannot write the outputs\n");
      return 1;
    }
    std::fwrite(counts.data(), sizeof(uint32_t), counts.size(), c);
    std::vector<uint32_t> chunk;
    chunk.reserve(2 * 65536);
    for (size_t k = 0; k < pairs.size(); k++)
    {
      chunk.push_back(static_cast<uint32_t>(pairs[k] >> 32));
      chunk.push_back(static_cast<uint32_t>(pairs[k]));
      if (chunk.size() == chunk.capacity() || k + 1 == pairs.size())
      {
        std::fwrite(chunk.data(), sizeof(uint32_t), chunk.size(), p);
        chunk.clear();
      }
    }
    std::fclose(c);
    std::fclose(p);
  }
  return 0;
}
