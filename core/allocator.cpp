#include "core/allocator.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <climits>

namespace isoslice {

bool retain_freed_memory(const AllocatorOptions& opts) {
#if defined(__GLIBC__)
  auto as_int = [](size_t v) { return v > size_t{INT_MAX} ? INT_MAX : static_cast<int>(v); };
  return mallopt(M_TRIM_THRESHOLD, as_int(opts.keep_free_bytes)) == 1 &&
         mallopt(M_MMAP_THRESHOLD, as_int(opts.mmap_threshold_bytes)) == 1;
#else
  (void)opts;
  return false;
#endif
}

bool release_freed_memory() {
#if defined(__GLIBC__)
  malloc_trim(0);
  return true;
#else
  return false;
#endif
}

}  // namespace isoslice
