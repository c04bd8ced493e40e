#pragma once
// How much slower this build runs the same work than the default one: a sanitizer build takes
// 2..15x. The sanitizer test presets set BRACCIO_TEST_TIME_SCALE; a test multiplies by it the
// deadlines it waits within and the wall-clock limits it configures, never a figure it asserts
// about the product (a period, a latency bound), so a slow build gets time, not a looser check.

#include <chrono>
#include <cstdio>
#include <cstdlib>

namespace braccio::testing {

inline double time_scale() {
  static const double scale = [] {
    const char* text = std::getenv("BRACCIO_TEST_TIME_SCALE");
    if (text == nullptr || *text == '\0') return 1.0;
    char* end = nullptr;
    const double value = std::strtod(text, &end);
    if (end == text || *end != '\0' || !(value >= 1.0 && value <= 100.0)) {
      std::fprintf(stderr, "BRACCIO_TEST_TIME_SCALE='%s': give a number 1..100 (unset: 1)\n", text);
      std::exit(2);
    }
    return value;
  }();
  return scale;
}

template <class Rep, class Period>
std::chrono::milliseconds scaled(std::chrono::duration<Rep, Period> d) {
  return std::chrono::milliseconds(
      static_cast<long long>(std::chrono::duration<double, std::milli>(d).count() * time_scale()));
}

inline double scaled_seconds(double seconds) { return seconds * time_scale(); }

}  // namespace braccio::testing
