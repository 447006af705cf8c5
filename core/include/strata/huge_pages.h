/// @file huge_pages.h
/// @brief Transparent huge pages for the malloc heap, for the processes that hold a TSDF.
///
/// A bejanca volume was ~770 MB in ~350,000 leaf buffers of 2 kB (now ~590 MB: its
/// weights are 1 kB per leaf). With 4 kB pages, first touching them is ~200,000 page
/// faults, which on this kind of virtual machine was a third of reconstructing a version
/// (measured with float weights: 1.6-3.7 s without, 0.6-1.4 s with).
/// Debian 12's kernel has THP in "madvise" mode, and glibc (2.35+) madvises its heap
/// only when the tunable glibc.malloc.hugetlb=1 is set before the process starts. That
/// alone is not enough: the heap grows by sbrk in steps of 128 kB, and a huge page can
/// only back a 2 MB range the heap already spans, so most faults still took 4 kB pages
/// (measured: 781 MB of 2 kB buffers first touched in 0.34-1.36 s). With the heap grown
/// 64 MB at a time (glibc.malloc.top_pad) the same took 0.07-0.26 s (BENCHMARKS.md, TSDF
/// integration, session 9); the pad is address space, touched only where used (ingest's
/// peak RSS 1.195 GB without, 1.198 GB with). So a process that wants it re-executes itself once
/// with the tunables added; an operator can set GLIBC_TUNABLES themselves with
/// glibc.malloc.hugetlb in it (then nothing happens here), or STRATA_NO_HUGEPAGES=1 to
/// turn it off.
#pragma once

#include <malloc.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>

namespace strata {

/// Call first thing in main(). Returns only if no re-execution happened (or it failed).
inline void ReexecWithHugePageMalloc(char** argv) {
  if (std::getenv("STRATA_NO_HUGEPAGES")) return;
  const char* current = std::getenv("GLIBC_TUNABLES");
  if (current && std::strstr(current, "glibc.malloc.hugetlb")) return;  // set (or done)
  std::string value = current && *current ? std::string(current) + ":" : std::string();
  value += "glibc.malloc.hugetlb=1:glibc.malloc.top_pad=67108864";
  if (setenv("GLIBC_TUNABLES", value.c_str(), 1) != 0) return;
  execv("/proc/self/exe", argv);  // on failure: go on as we are
}

/// Gives the heap's free memory back to the system (glibc's malloc_trim): after work that
/// held a TSDF or two and let them go (a diff, a verification), so that a server's
/// resident size returns when a flood of such requests is over. It walks the heap under
/// the allocator's locks: call it after such work, never per request (a trim per cached
/// diff answer halved the soak's read rate).
inline void ReturnFreeMemory() { malloc_trim(0); }

}  // namespace strata
