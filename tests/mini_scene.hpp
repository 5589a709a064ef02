#pragma once
// The small scene the scene-loader tests edit line by line (test_scene,
// test_hostile_input): the paper's particles in a 4 x 2 x 4 cm box, periodic in
// x and y (2 cm = 5 d thick, so the default cutoff d + skin = 6 mm is below half
// of it), one floor wall, 50 particles.
#include <gtest/gtest.h>

#include <string>

namespace slugflow::test {

inline const std::string mini_scene = R"([scene]
name = "mini"
[domain]
lo = [0.0, 0.0, 0.0]
length = [0.04, 0.02, 0.04]
periodic = [true, true, false]
[[walls]]
axis = "z"
position = 0.0
normal = 1
[material]
diameter = 0.004
density = 922.0
youngs_modulus = 1.0e7
poisson_ratio = 0.33
sliding_friction = 0.3
damping = 0.1
[[insert]]
region = "layer"
height = 0.04
count = 50
[time]
dt = 2.5e-6
end = 0.01
)";

// `text` with its one line equal to `line` replaced by `with` ("" deletes it);
// a line not found exactly once is a test failure.
inline std::string edit_line(const std::string& text, const std::string& line, const std::string& with) {
  const std::string needle = line + "\n";
  const auto at = text.find(needle);
  if (at == std::string::npos || text.find(needle, at + 1) != std::string::npos) {
    ADD_FAILURE() << "edit: line '" << line << "' not found exactly once";
    return text;
  }
  return text.substr(0, at) + (with.empty() ? "" : with + "\n") + text.substr(at + needle.size());
}

}  // namespace slugflow::test
