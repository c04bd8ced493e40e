#pragma once
// FUZZ_CHECK: an invariant of a fuzz target. A broken one prints what broke and aborts, which
// libFuzzer reports as a crash (saving the input) and the corpus replay as a failed test.

#include <cstdio>
#include <cstdlib>
#include <string>

namespace braccio::fuzz {

[[noreturn]] inline void invariant_broken(const char* condition, const std::string& detail,
                                          const char* file, int line) {
  std::fprintf(stderr, "%s:%d: invariant broken: %s\n  %s\n", file, line, condition,
               detail.c_str());
  std::abort();
}

/// With BRACCIO_FUZZ_TRACE set, what each input came to (to review a corpus: which seeds plan,
/// which are refused and why). Off by default: it would be most of a fuzzing run's time.
inline bool tracing() {
  static const bool on = std::getenv("BRACCIO_FUZZ_TRACE") != nullptr;
  return on;
}

inline void trace(const std::string& line) {
  if (tracing()) std::fprintf(stderr, "  %s\n", line.c_str());
}

}  // namespace braccio::fuzz

// `detail` is only built when the check fails.
#define FUZZ_CHECK(condition, detail)                                                              \
  do {                                                                                             \
    if (!(condition)) ::braccio::fuzz::invariant_broken(#condition, (detail), __FILE__, __LINE__); \
  } while (false)
