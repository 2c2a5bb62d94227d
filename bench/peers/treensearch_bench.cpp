// TreeNSearch (Fernandez-Fernandez et al., SIGGRAPH Asia 2022: an AVX octree,
// float distances, radius cast to float) as a peer of sphnb, fixed radius,
// per-particle lists in both directions (its only output); or with per-point
// radii (--radii, its variable-radius mode): list i holds the points within
// i's radius (sphnb's gather), with --symmetric also those whose radius
// reaches i (sphnb's symmetric definition).
//
//   treensearch_bench --radius R | --radii F.f32 [--symmetric] [--threads T]
//                     [--repeat K] [--counts-out F] [--pairs-out F] INPUT.f32
//
// Prints one JSON line: the first run() (a fresh object, what one search of a
// frame costs), the median of K more run()s on the same points (what a solver
// stepping sees), then the same after its own z-sort (prepare_zsort +
// apply_zsort reorder the points in place; its timing is reported apart).
// Counts and pairs come from the first run, in the caller's order, for
// compare_result against sphnb's exact answer.
#include "TreeNSearch.h"

#include "peer_common.h"

int main(int argc, char** argv)
{
  peer::options o = peer::parse(argc, argv, "treensearch_bench");
  std::vector<float> points = peer::read_f32(o.input);
  const int n = static_cast<int>(points.size() / 3);

  double t0 = peer::now();
  tns::TreeNSearch search;
  std::vector<float> radii;
  int set;
  if (o.radii.empty())
  {
    search.set_search_radius(static_cast<float>(o.radius));
    set = search.add_point_set(points.data(), n);
  }
  else
  {
    radii = peer::read_f32(o.radii, 1);
    if (radii.size() != static_cast<size_t>(n))
    {
      std::fprintf(stderr, "treensearch_bench: %zu radii for %d points\n", radii.size(), n);
      return 1;
    }
    set = search.add_point_set(points.data(), radii.data(), n);
    search.set_symmetric_search(o.symmetric);
  }
  search.set_n_threads(o.threads);
  search.set_active_search(set, set);
  search.run();
  double first = peer::now() - t0;

  uint64_t entries = 0;
  for (int i = 0; i < n; ++i)
    entries += static_cast<uint64_t>(search.get_neighborlist(0, 0, i).size());
  peer::write_outputs(o, static_cast<size_t>(n), [&](size_t i, auto put) {
    tns::NeighborList list = search.get_neighborlist(0, 0, static_cast<int>(i));
    for (int k = 0; k < list.size(); ++k)
      put(static_cast<uint32_t>(list[k]));
  });

  double repeat = peer::median_of_runs(o.repeat, [&] { search.run(); });

  double tz = peer::now();
  search.prepare_zsort();
  search.apply_zsort(0, points.data(), 3);
  if (!radii.empty())
    search.apply_zsort(0, radii.data(), 1);
  double zsort = peer::now() - tz;
  double zsorted = peer::median_of_runs(o.repeat, [&] { search.run(); });

  peer::print_result("TreeNSearch", static_cast<size_t>(n), entries, o.threads, { first, repeat, zsort, zsorted });
  return 0;
}
