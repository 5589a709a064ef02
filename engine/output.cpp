#include "engine/output.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>

namespace slugflow {

void write_atomic(const std::filesystem::path& path, std::string_view bytes, bool sync) {
  const std::string tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw IoError(fmt::format("cannot write {}: {}", tmp, std::strerror(errno)));
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      throw IoError(fmt::format("cannot write {}: {}", tmp, std::strerror(err)));
    }
    done += static_cast<std::size_t>(w);
  }
  if (sync && ::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    throw IoError(fmt::format("cannot sync {}: {}", tmp, std::strerror(err)));
  }
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw IoError(fmt::format("cannot write {}: {}", tmp, std::strerror(err)));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw IoError(fmt::format("cannot rename {} to {}: {}", tmp, path.string(), std::strerror(err)));
  }
}

namespace {

// Appended raw data: per array a UInt64 byte count then the values.
class Appender {
 public:
  template <class T>
  std::size_t add(const T* data, std::size_t count) {
    const std::size_t offset = blob_.size();
    const std::uint64_t bytes = count * sizeof(T);
    blob_.append(reinterpret_cast<const char*>(&bytes), sizeof(bytes));
    blob_.append(reinterpret_cast<const char*>(data), bytes);
    return offset;
  }
  const std::string& blob() const { return blob_; }

 private:
  std::string blob_;
};

}  // namespace

std::string vtp_particles(const ParticleStore& p) {
  const std::size_t n = p.size();
  Appender app;
  std::vector<double> xyz(3 * n);
  auto interleave = [&](const auto& a, const auto& b, const auto& c) {
    for (std::size_t i = 0; i < n; ++i) {
      xyz[3 * i] = a[i];
      xyz[3 * i + 1] = b[i];
      xyz[3 * i + 2] = c[i];
    }
    return app.add(xyz.data(), xyz.size());
  };
  std::string arrays;
  auto vec_array = [&](const char* name, std::size_t off) {
    arrays += fmt::format(
        "        <DataArray type=\"Float64\" Name=\"{}\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{}\"/>\n",
        name, off);
  };
  const std::size_t off_points = interleave(p.x, p.y, p.z);
  const std::size_t off_id = app.add(p.id.data(), n);
  const std::size_t off_radius = app.add(p.radius.data(), n);
  const std::size_t off_v = interleave(p.vx, p.vy, p.vz);
  const std::size_t off_w = interleave(p.wx, p.wy, p.wz);
  const std::size_t off_f = interleave(p.fx, p.fy, p.fz);
  std::vector<std::int64_t> conn(n);
  for (std::size_t i = 0; i < n; ++i) conn[i] = static_cast<std::int64_t>(i);
  const std::size_t off_conn = app.add(conn.data(), n);
  for (std::size_t i = 0; i < n; ++i) conn[i] = static_cast<std::int64_t>(i + 1);
  const std::size_t off_offs = app.add(conn.data(), n);
  vec_array("velocity", off_v);
  vec_array("omega", off_w);
  vec_array("force", off_f);

  std::string out = fmt::format(
      "<?xml version=\"1.0\"?>\n"
      "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
      "  <PolyData>\n"
      "    <Piece NumberOfPoints=\"{0}\" NumberOfVerts=\"{0}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n"
      "      <PointData Scalars=\"radius\" Vectors=\"velocity\">\n"
      "        <DataArray type=\"Int64\" Name=\"id\" format=\"appended\" offset=\"{1}\"/>\n"
      "        <DataArray type=\"Float64\" Name=\"radius\" format=\"appended\" offset=\"{2}\"/>\n"
      "{3}"
      "      </PointData>\n"
      "      <Points>\n"
      "        <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{4}\"/>\n"
      "      </Points>\n"
      "      <Verts>\n"
      "        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"appended\" offset=\"{5}\"/>\n"
      "        <DataArray type=\"Int64\" Name=\"offsets\" format=\"appended\" offset=\"{6}\"/>\n"
      "      </Verts>\n"
      "    </Piece>\n"
      "  </PolyData>\n"
      "  <AppendedData encoding=\"raw\">\n_",
      n, off_id, off_radius, arrays, off_points, off_conn, off_offs);
  out += app.blob();
  out += "\n  </AppendedData>\n</VTKFile>\n";
  return out;
}

std::string vti_cells(const int n[3], const double spacing[3], const std::vector<CellArray>& arrays) {
  const std::size_t cells = static_cast<std::size_t>(n[0]) * n[1] * n[2];
  Appender app;
  std::string decl;
  std::vector<double> packed;
  for (const CellArray& a : arrays) {
    const std::size_t nc = a.components.size();
    packed.resize(nc * cells);
    for (std::size_t c = 0; c < cells; ++c)
      for (std::size_t k = 0; k < nc; ++k) packed[nc * c + k] = a.components[k][c];
    const std::size_t off = app.add(packed.data(), packed.size());
    decl += fmt::format(
        "        <DataArray type=\"Float64\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"appended\" offset=\"{}\"/>\n",
        a.name, nc, off);
  }
  std::string out = fmt::format(
      "<?xml version=\"1.0\"?>\n"
      "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
      "  <ImageData WholeExtent=\"0 {0} 0 {1} 0 {2}\" Origin=\"0 0 0\" Spacing=\"{3:.17g} {4:.17g} {5:.17g}\">\n"
      "    <Piece Extent=\"0 {0} 0 {1} 0 {2}\">\n"
      "      <CellData>\n{6}      </CellData>\n"
      "    </Piece>\n"
      "  </ImageData>\n"
      "  <AppendedData encoding=\"raw\">\n_",
      n[0], n[1], n[2], spacing[0], spacing[1], spacing[2], decl);
  out += app.blob();
  out += "\n  </AppendedData>\n</VTKFile>\n";
  return out;
}

void PvdSeries::add(double time, const std::string& file, int part) {
  entries_.push_back({time, file, part});
  write();
}

void PvdSeries::write() const {
  std::string out =
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
      "  <Collection>\n";
  for (const auto& e : entries_)
    out += fmt::format("    <DataSet timestep=\"{:.9g}\" group=\"\" part=\"{}\" file=\"{}\"/>\n", e.time, e.part, e.file);
  out += "  </Collection>\n</VTKFile>\n";
  write_atomic(path_, out);
}

CsvSeries::CsvSeries(std::filesystem::path path, std::vector<std::string> columns)
    : path_(std::move(path)), columns_(columns.size()) {
  for (std::size_t i = 0; i < columns.size(); ++i) header_ += (i ? "," : "") + columns[i];
  header_ += '\n';
}

void CsvSeries::add_row(const std::vector<double>& values) {
  if (values.size() != columns_) throw std::logic_error("CsvSeries: row has the wrong number of columns");
  std::string row;
  // 10 significant digits, but every digit of an integer (a step, a count):
  // "{:.10g}" would write step 12 345 678 901 as 1.23456789e+10. Integers
  // below 1e10 print the same either way.
  for (std::size_t i = 0; i < values.size(); ++i) {
    const double v = values[i];
    const bool whole = std::abs(v) < 0x1p53 && v == std::trunc(v);
    row += whole ? fmt::format("{}{:.0f}", i ? "," : "", v) : fmt::format("{}{:.10g}", i ? "," : "", v);
  }
  row += '\n';
  rows_.push_back(std::move(row));
}

void CsvSeries::flush() const {
  std::string out = header_;
  for (const auto& r : rows_) out += r;
  write_atomic(path_, out);
}

}  // namespace slugflow
