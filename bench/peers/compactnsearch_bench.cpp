// CompactNSearch (Band et al. 2018, the SPlisHSPlasH search: a compact hashed
// grid) as a peer of sphnb, built as its own CMakeLists does by default
// (USE_DOUBLE: double coordinates; it tests d2 < r2, strictly), per-particle
// lists in both directions, OpenMP threads.
//
//   compactnsearch_bench --radius R [--threads T] [--repeat K]
//                        [--counts-out F] [--pairs-out F] INPUT.f32
//
// Prints one JSON line: the first find_neighbors() of a fresh object, the
// median of K more on the same points, then the same after its z_sort() with
// the points reordered by sort_field (the sort's time reported apart).
#include <CompactNSearch>

#include <omp.h>

#include "peer_common.h"

// One particle's coordinates, the element type sort_field() reorders.
struct particle_xyz
{
  CompactNSearch::Real x[3];
};

int main(int argc, char** argv)
{
  peer::options o = peer::parse(argc, argv, "compactnsearch_bench");
  std::vector<float> input = peer::read_f32(o.input);
  const size_t n = input.size() / 3;
  std::vector<CompactNSearch::Real> points(input.begin(), input.end());
  omp_set_num_threads(o.threads);

  double t0 = peer::now();
  CompactNSearch::NeighborhoodSearch search(static_cast<CompactNSearch::Real>(o.radius), true);
  search.add_point_set(points.data(), n, true, true, true);
  search.find_neighbors();
  double first = peer::now() - t0;

  const CompactNSearch::PointSet& set = search.point_set(0);
  uint64_t entries = 0;
  for (size_t i = 0; i < n; ++i)
    entries += set.n_neighbors(0, static_cast<unsigned int>(i));
  peer::write_outputs(o, n, [&](size_t i, auto put) {
    const unsigned int ii = static_cast<unsigned int>(i);
    for (size_t k = 0; k < set.n_neighbors(0, ii); ++k)
      put(set.neighbor(0, ii, static_cast<unsigned int>(k)));
  });

  double repeat = peer::median_of_runs(o.repeat, [&] { search.find_neighbors(); });

  double tz = peer::now();
  search.z_sort();
  set.sort_field(reinterpret_cast<particle_xyz*>(points.data()));
  double zsort = peer::now() - tz;
  double zsorted = peer::median_of_runs(o.repeat, [&] { search.find_neighbors(); });

  peer::print_result("CompactNSearch", n, entries, o.threads, { first, repeat, zsort, zsorted });
  return 0;
}
