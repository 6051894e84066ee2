#pragma once
// Timing for the C++ benchmarks: the median over repeated runs of a call's time.
#include <algorithm>
#include <chrono>
#include <vector>

namespace gpis_grasp::bench {

/// Median over `repeats` runs of the time per call in microseconds; call(i) for i < iterations.
template <class F>
double us_per_call(F&& call, int iterations, int repeats = 7) {
  std::vector<double> runs;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < iterations; ++i) call(i);
    const auto t1 = std::chrono::steady_clock::now();
    runs.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count() / iterations);
  }
  std::sort(runs.begin(), runs.end());
  return runs[runs.size() / 2];
}

}  // namespace gpis_grasp::bench
