// Process memory figures, for reports and for tests that bound peak memory.
#pragma once

#include <cstdint>

namespace meshpipe {

/// Peak resident set size of this process so far (VmHWM), in bytes; 0 if unknown.
uint64_t peak_rss_bytes();
/// Current resident set size (VmRSS), in bytes; 0 if unknown.
uint64_t current_rss_bytes();
/// Reset the peak to the current size (Linux: writes 5 to /proc/self/clear_refs); returns
/// false where the kernel does not allow it.
bool reset_peak_rss();
/// Hand the memory malloc holds free back to the system (glibc: malloc_trim), so that what one
/// phase of an operation freed does not count as resident in the next.
void release_free_memory();

}  // namespace meshpipe
