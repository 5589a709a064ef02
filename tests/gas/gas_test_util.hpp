#pragma once
// Shared by the gas tests.
#include <cstdio>
#include <string>

// Test properties in scientific notation (std::to_string would print 0.000000).
[[maybe_unused]] inline std::string sci(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4e", v);
  return b;
}
