#include "gpis/memory.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <string>

#include "gpis/factor_storage.hpp"

namespace gpis_grasp::gpis {
namespace {

constexpr std::size_t kUnknown = std::numeric_limits<std::size_t>::max();
// A cgroup limit at or above this is "no limit" (v1 writes 2^63 rounded down to a page).
constexpr std::uint64_t kNoLimit = std::uint64_t(1) << 62;

/// The first number of a file ("max" and unreadable files give nothing).
std::optional<std::uint64_t> read_number(const std::string& path) {
  std::ifstream f(path);
  std::uint64_t v = 0;
  if (!(f >> v)) return std::nullopt;
  return v;
}

/// The value of `key` in a file of "key value" lines (/proc/meminfo, memory.stat).
std::optional<std::uint64_t> read_key(const std::string& path, const std::string& key) {
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    std::istringstream is(line);
    std::string k;
    std::uint64_t v = 0;
    if (!(is >> k >> v)) continue;
    if (!k.empty() && k.back() == ':') k.pop_back();
    if (k == key) return v;
  }
  return std::nullopt;
}

bool exists(const std::string& path) { return std::ifstream(path).good(); }

/// The process's cgroup paths from /proc/self/cgroup: the v2 one (line "0::/path") and the v1
/// memory controller's.
void own_cgroups(std::string& v2, std::string& v1_memory) {
  std::ifstream f("/proc/self/cgroup");
  std::string line;
  while (std::getline(f, line)) {
    const auto a = line.find(':');
    const auto b = a == std::string::npos ? a : line.find(':', a + 1);
    if (b == std::string::npos) continue;
    const std::string controllers = line.substr(a + 1, b - a - 1);
    const std::string path = line.substr(b + 1);
    if (line.compare(0, a, "0") == 0 && controllers.empty()) v2 = path;
    std::istringstream is(controllers);
    for (std::string c; std::getline(is, c, ',');) {
      if (c == "memory") v1_memory = path;
    }
  }
}

/// limit - (usage - inactive file cache), or kUnknown without a limit.
std::size_t headroom(std::uint64_t limit, std::uint64_t usage, std::uint64_t inactive_file) {
  if (limit >= kNoLimit) return kUnknown;
  const std::uint64_t used = usage > inactive_file ? usage - inactive_file : 0;
  return limit > used ? static_cast<std::size_t>(limit - used) : 0;
}

/// cgroup v2: the smallest headroom of the process's cgroup and its ancestors (a limit anywhere
/// above applies). In a cgroup namespace the path may not resolve; the root then stands for it.
std::size_t cgroup_v2_headroom(const std::string& path) {
  const std::string root = "/sys/fs/cgroup";
  if (!exists(root + "/cgroup.controllers")) return kUnknown;
  std::string dir = path;
  if (!exists(root + dir + "/memory.max")) dir = "";
  std::size_t best = kUnknown;
  for (;;) {
    const std::string d = root + dir;
    std::ifstream f(d + "/memory.max");
    std::string text;
    if (f >> text && text != "max") {
      const auto limit = read_number(d + "/memory.max");
      const auto usage = read_number(d + "/memory.current");
      if (limit && usage) {
        best = std::min(best, headroom(*limit, *usage,
                                       read_key(d + "/memory.stat", "inactive_file").value_or(0)));
      }
    }
    if (dir.empty() || dir == "/") break;
    dir = dir.substr(0, dir.find_last_of('/'));
  }
  return best;
}

/// cgroup v1: memory.stat's hierarchical_memory_limit already takes the ancestors' limits.
std::size_t cgroup_v1_headroom(const std::string& path) {
  const std::string root = "/sys/fs/cgroup/memory";
  std::string d = root + path;
  if (!exists(d + "/memory.usage_in_bytes")) d = root;
  const auto limit = read_key(d + "/memory.stat", "hierarchical_memory_limit");
  const auto usage = read_number(d + "/memory.usage_in_bytes");
  if (!limit || !usage) return kUnknown;
  return headroom(*limit, *usage, read_key(d + "/memory.stat", "total_inactive_file").value_or(0));
}

}  // namespace

std::size_t available_memory() {
  std::size_t avail = kUnknown;
  if (const auto kb = read_key("/proc/meminfo", "MemAvailable")) {
    avail = static_cast<std::size_t>(*kb) * 1024;
  }
  std::string v2, v1;
  own_cgroups(v2, v1);
  avail = std::min(avail, cgroup_v2_headroom(v2));
  if (!v1.empty()) avail = std::min(avail, cgroup_v1_headroom(v1));
  return avail;
}

std::size_t memory_for(double bytes) {
  if (bytes < kCheckedBytes) return kUnknown;
  const std::size_t avail = available_memory();
  // The factor storage kept for reuse is memory the GP can give back: it is, when needed.
  if (static_cast<double>(avail) < bytes && release_recycled_storage() > 0) {
    return available_memory();
  }
  return avail;
}

std::string readable_bytes(double bytes) {
  char buf[32];
  const double gib = bytes / (1024.0 * 1024.0 * 1024.0);
  if (gib >= 1.0) {
    std::snprintf(buf, sizeof buf, "%.1f GiB", gib);
  } else {
    std::snprintf(buf, sizeof buf, "%.1f MiB", bytes / (1024.0 * 1024.0));
  }
  return buf;
}

void require_memory(double bytes, std::size_t available, const std::string& what,
                    const std::string& advice) {
  if (available == kUnknown || bytes <= static_cast<double>(available)) return;
  throw InsufficientMemory(what + " needs " + readable_bytes(bytes) + ", more than the " +
                           readable_bytes(static_cast<double>(available)) + " available; " +
                           advice);
}

}  // namespace gpis_grasp::gpis
