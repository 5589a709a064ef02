// Structured Cartesian grid of the gas solver (SPEC §3).
//
// Cells are numbered x-fastest: c = i + nx * (j + ny * k). Every field is one
// contiguous std::vector<double> of nx*ny*nz values, so an x-line is a
// contiguous run of memory and the linear solvers stream along it.
//
// Axes follow SPEC §1: x along the pipe (flow, may be periodic), y through
// the thickness, z up (gravity −z). ny = 1 with symmetry planes at both y
// faces is the paper's 2D case: the solver then never computes a y flux and
// never solves for v (`Grid::has_y() == false`).
#pragma once

#include <array>
#include <cstddef>
#include <string>

namespace slugflow::gas {

struct Grid {
  int nx = 1, ny = 1, nz = 1;
  double lx = 1.0, ly = 1.0, lz = 1.0;  // domain lengths [m]

  [[nodiscard]] double dx() const { return lx / nx; }
  [[nodiscard]] double dy() const { return ly / ny; }
  [[nodiscard]] double dz() const { return lz / nz; }
  [[nodiscard]] std::array<int, 3> n() const { return {nx, ny, nz}; }
  [[nodiscard]] std::array<double, 3> h() const { return {dx(), dy(), dz()}; }
  [[nodiscard]] double volume() const { return dx() * dy() * dz(); }
  // Area of a face normal to direction d.
  [[nodiscard]] double area(int d) const {
    const auto hh = h();
    return hh[0] * hh[1] * hh[2] / hh[d];
  }
  [[nodiscard]] std::size_t cells() const {
    return static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny) * static_cast<std::size_t>(nz);
  }
  [[nodiscard]] std::size_t stride(int d) const {
    return d == 0 ? 1u : d == 1 ? static_cast<std::size_t>(nx) : static_cast<std::size_t>(nx) * ny;
  }
  [[nodiscard]] std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(ny) * k);
  }
  // y is an active direction only with more than one cell through the thickness.
  [[nodiscard]] bool has_y() const { return ny > 1; }
  // Cell-centre coordinates.
  [[nodiscard]] double xc(int i) const { return (i + 0.5) * dx(); }
  [[nodiscard]] double yc(int j) const { return (j + 0.5) * dy(); }
  [[nodiscard]] double zc(int k) const { return (k + 0.5) * dz(); }

  // Throws std::invalid_argument naming the key, the value and the allowed range.
  void validate() const;
};

// Boundary kinds. Periodic is allowed only on the two x faces together.
enum class BcType { Wall, Symmetry, Periodic, Inlet, Outlet };

struct FaceBc {
  BcType type = BcType::Wall;
  std::array<double, 3> velocity{0.0, 0.0, 0.0};  // wall velocity (tangential) or inlet velocity (interstitial)
  double pressure = 0.0;                            // outlet static pressure
};

// faces[d][0] is the min face of direction d, faces[d][1] the max face.
struct Boundaries {
  std::array<std::array<FaceBc, 2>, 3> faces{};
  [[nodiscard]] bool periodic_x() const { return faces[0][0].type == BcType::Periodic; }
  [[nodiscard]] bool has_outlet() const;
  void validate(const Grid& g) const;

  // The paper's channel: periodic along x, symmetry planes in y, no-slip walls in z.
  static Boundaries periodic_channel();
};

std::string to_string(BcType t);

}  // namespace slugflow::gas
