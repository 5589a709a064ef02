#pragma once
// Output files, each written atomically: the bytes go to NAME.tmp, are flushed
// (and fsync'ed when asked) and renamed over NAME, so a reader or a crash never
// sees half a file. Failures throw IoError naming the path and the OS error.
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "engine/particles.hpp"

namespace slugflow {

struct IoError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

void write_atomic(const std::filesystem::path& path, std::string_view bytes, bool sync = false);

// VTK XML PolyData (.vtp) of the particles: points, vertex cells and the
// fields id, radius, velocity, omega, force; raw appended binary, UInt64 headers.
std::string vtp_particles(const ParticleStore& p);

// A cell field for vti_cells: 1 component (scalar) or 3 (vector), each a
// pointer to nx*ny*nz values in x-fastest order.
struct CellArray {
  std::string name;
  std::vector<const double*> components;
};
// VTK XML ImageData (.vti) of cell data on a uniform grid from the origin;
// raw appended binary, UInt64 headers.
std::string vti_cells(const int n[3], const double spacing[3], const std::vector<CellArray>& arrays);

// ParaView collection of time steps (.pvd), rewritten whole at every frame.
class PvdSeries {
 public:
  explicit PvdSeries(std::filesystem::path path) : path_(std::move(path)) {}
  void add(double time, const std::string& file, int part = 0);
  void write() const;
  std::size_t size() const { return entries_.size(); }
  template <class Ar>
  void serialize(Ar& ar) {  // checkpoints
    ar(entries_);
  }

 private:
  struct Entry {
    double time;
    std::string file;
    int part;
    template <class Ar>
    void serialize(Ar& ar) {
      ar(time);
      ar(file);
      ar(part);
    }
  };
  std::filesystem::path path_;
  std::vector<Entry> entries_;
};

// A CSV time series kept in memory and rewritten atomically on flush().
class CsvSeries {
 public:
  CsvSeries(std::filesystem::path path, std::vector<std::string> columns);
  void add_row(const std::vector<double>& values);
  void flush() const;
  std::size_t rows() const { return rows_.size(); }
  template <class Ar>
  void serialize(Ar& ar) {  // checkpoints: the rows so far (the header is the run's)
    ar(rows_);
  }

 private:
  std::filesystem::path path_;
  std::string header_;
  std::vector<std::string> rows_;
  std::size_t columns_;
};

}  // namespace slugflow
