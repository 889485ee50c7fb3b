// Process-wide allocator tuning for programs that run many jobs.
#pragma once

#include <cstddef>

namespace isoslice {

struct AllocatorOptions {
  /// Freed memory up to this much is kept for reuse instead of being handed
  /// back to the kernel (glibc M_TRIM_THRESHOLD, all arenas).
  size_t keep_free_bytes = size_t{512} << 20;
  /// Blocks below this size come from the heap rather than their own mmap,
  /// which would be unmapped on free (glibc M_MMAP_THRESHOLD; fixed, so it
  /// no longer adapts).
  size_t mmap_threshold_bytes = size_t{32} << 20;  // glibc's maximum on 64-bit
};

/// Makes freed memory stay in the process for the next job. glibc otherwise
/// trims arenas (madvise) and unmaps large blocks after every job, and the
/// next job faults every page in again: on virtual machines a page fault
/// costs microseconds, and with small jobs that was a third of the server's
/// time. The resident size stays near its peak between jobs, and the peak
/// of a large job rises somewhat (about 10% for a 1M-face extraction: heap
/// blocks fragment where separate mappings would not). Returns false where
/// the C library offers no such control.
bool retain_freed_memory(const AllocatorOptions& opts = {});

/// Hands memory freed so far back to the kernel, in every arena (glibc
/// malloc_trim). Memory a thread freed stays in that thread's arena, where
/// other threads cannot reuse it: a large job calls this between receiving
/// its input (on the RPC threads) and computing (on the pool), so that the
/// receive buffers do not add to its peak. Returns false where the C
/// library offers no such control.
bool release_freed_memory();

}  // namespace isoslice
