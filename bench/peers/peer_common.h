// Shared by the peer benchmark programs (treensearch_bench.cpp,
// compactnsearch_bench.cpp): argument parsing, input, timing, and the
// output files compare_result reads. Not part of the library; the peers'
// sources come from the folder given to CMake as SPHNB_PEERS_DIR.
#ifndef SPHNB_BENCH_PEER_COMMON_H
#define SPHNB_BENCH_PEER_COMMON_H

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace peer
{

struct options
{
  double radius = 0.0;
  int threads = 2;
  int repeat = 5;
  std::string input, counts_out, pairs_out;
  // per-point radii (float32, one a point) instead of --radius, and whether
  // a point's list also holds the points whose radius reaches it
  std::string radii;
  bool symmetric = false;
};

inline double now()
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
    .count();
}

inline double median(std::vector<double> v)
{
  if (v.empty())
    return 0.0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

// The median wall time of `repeat` calls of `step`.
template <typename Step>
double median_of_runs(int repeat, Step step)
{
  std::vector<double> seconds;
  for (int k = 0; k < repeat; ++k)
  {
    double t = now();
    step();
    seconds.push_back(now() - t);
  }
  return median(seconds);
}

struct timings
{
  double first, repeat, zsort, zsorted_repeat;
};

// The one JSON line bench_peers.py reads.
inline void print_result(const char* peer_name, size_t n, uint64_t list_entries, int threads,
  const timings& t)
{
  std::printf("{\"peer\":\"%s\",\"n\":%zu,\"list_entries\":%llu,\"pairs\":%llu,"
              "\"threads\":%d,\"first_seconds\":%.6f,\"repeat_seconds\":%.6f,"
              "\"zsort_seconds\":%.6f,\"zsorted_repeat_seconds\":%.6f}\n",
    peer_name, n, static_cast<unsigned long long>(list_entries),
    static_cast<unsigned long long>(list_entries / 2), threads, t.first, t.repeat, t.zsort,
    t.zsorted_repeat);
}

inline options parse(int argc, char** argv, const char* name)
{
  options o;
  for (int i = 1; i < argc; ++i)
  {
    std::string a = argv[i];
    const char* v = i + 1 < argc ? argv[i + 1] : nullptr;
    if (a == "--radius" && v)
      o.radius = std::strtod(argv[++i], nullptr);
    else if (a == "--threads" && v)
      o.threads = std::atoi(argv[++i]);
    else if (a == "--repeat" && v)
      o.repeat = std::atoi(argv[++i]);
    else if (a == "--counts-out" && v)
      o.counts_out = argv[++i];
    else if (a == "--pairs-out" && v)
      o.pairs_out = argv[++i];
    else if (a == "--radii" && v)
      o.radii = argv[++i];
    else if (a == "--symmetric")
      o.symmetric = true;
    else if (a[0] != '-' && o.input.empty())
      o.input = a;
    else
    {
      std::fprintf(stderr,
        "usage: %s --radius R | --radii F.f32 [--symmetric] [--threads T] [--repeat K] "
        "[--counts-out F] [--pairs-out F] INPUT.f32\n",
        name);
      std::exit(2);
    }
  }
  if (!(o.radius > 0 || !o.radii.empty()) || o.input.empty() || o.threads < 1 || o.repeat < 1)
  {
    std::fprintf(stderr, "%s: a radius > 0, threads >= 1, repeat >= 1 and an input are needed\n",
      name);
    std::exit(2);
  }
  return o;
}

// Little-endian float32 values, `group` at a time (3: x y z triples of
// data/generate.py; 1: per-point radii).
inline std::vector<float> read_f32(const std::string& path, size_t group = 3)
{
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f)
  {
    std::fprintf(stderr, "cannot read %s\n", path.c_str());
    std::exit(1);
  }
  std::fseek(f, 0, SEEK_END);
  long bytes = std::ftell(f);
  std::fseek(f, 0, SEEK_SET);
  std::vector<float> p(static_cast<size_t>(bytes) / sizeof(float) / group * group);
  if (std::fread(p.data(), sizeof(float), p.size(), f) != p.size())
  {
    std::fprintf(stderr, "short read of %s\n", path.c_str());
    std::exit(1);
  }
  std::fclose(f);
  return p;
}

// Writes what compare_result reads: N uint32 counts, and the pairs (i, j),
// i < j, sorted by i then j, from per-particle lists holding both directions.
template <typename ListOf>
void write_outputs(const options& o, size_t n, ListOf list_of)
{
  std::FILE* counts = o.counts_out.empty() ? nullptr : std::fopen(o.counts_out.c_str(), "wb");
  std::FILE* pairs = o.pairs_out.empty() ? nullptr : std::fopen(o.pairs_out.c_str(), "wb");
  std::vector<uint32_t> row;
  for (size_t i = 0; i < n; ++i)
  {
    row.clear();
    uint32_t count = 0;
    list_of(i, [&](uint32_t j) {
      ++count;
      if (j > i)
        row.push_back(j);
    });
    if (counts)
      std::fwrite(&count, sizeof count, 1, counts);
    if (pairs)
    {
      std::sort(row.begin(), row.end());
      for (uint32_t j : row)
      {
        uint32_t pair[2] = { static_cast<uint32_t>(i), j };
        std::fwrite(pair, sizeof pair, 1, pairs);
      }
    }
  }
  if (counts)
    std::fclose(counts);
  if (pairs)
    std::fclose(pairs);
}

} // namespace peer

#endif
