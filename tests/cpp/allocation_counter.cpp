// Counts every heap allocation of the process. In a normal build it interposes glibc's allocation
// functions, forwarding to its __libc_* entry points; under AddressSanitizer, which owns malloc
// itself, it counts through the sanitizer's allocation hooks instead.
#include "allocation_counter.hpp"

#include <atomic>
#include <cerrno>
#include <cstddef>

#if defined(__SANITIZE_ADDRESS__)
#define GPIS_GRASP_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define GPIS_GRASP_ASAN 1
#endif
#endif

#ifdef GPIS_GRASP_ASAN
// From the sanitizers' allocator interface (sanitizer/allocator_interface.h, not installed with
// every compiler): hooks called on every allocation and deallocation.
extern "C" int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void*,
                                                                             std::size_t),
                                                         void (*free_hook)(const volatile void*));
#endif

namespace {
std::atomic<long> g_allocations{0};
void count() { g_allocations.fetch_add(1, std::memory_order_relaxed); }
}  // namespace

#ifdef GPIS_GRASP_ASAN

namespace {
void on_malloc(const volatile void*, std::size_t) { count(); }
void on_free(const volatile void*) {}
// Installed before main, so static initialisers' allocations are counted as they are without ASan.
const int g_hooks_installed = __sanitizer_install_malloc_and_free_hooks(on_malloc, on_free);
}  // namespace

#else

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);
}

extern "C" {
void* malloc(std::size_t size) {
  count();
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) {
  count();
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t size) {
  count();
  return __libc_realloc(p, size);
}
void* memalign(std::size_t alignment, std::size_t size) {
  count();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) { return memalign(alignment, size); }
int posix_memalign(void** out, std::size_t alignment, std::size_t size) {
  *out = memalign(alignment, size);
  return *out ? 0 : ENOMEM;
}
void free(void* p) { __libc_free(p); }
}

#endif

namespace gpis_grasp::testing {

long allocation_count() { return g_allocations.load(); }

}  // namespace gpis_grasp::testing
