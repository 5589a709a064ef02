// Output files (issue 2 item 8): atomic writes, the VTK XML PolyData frame
// decoded byte for byte, the ParaView .pvd series, and the CSV time series.
#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "engine/output.hpp"
#include "engine/particles.hpp"
#include "test_files.hpp"

namespace slugflow {
namespace {

namespace fs = std::filesystem;

// A fresh directory per test, removed afterwards.
struct TempDir : test::TempDir {
  TempDir() : test::TempDir("slugflow_test_output") {}
};
using test::slurp;

std::vector<fs::path> tmp_files(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().extension() == ".tmp") out.push_back(e.path());
  return out;
}

// ---- write_atomic -------------------------------------------------------------------

TEST(Output, WriteAtomicCreatesAndReplacesLeavingNoTmp) {
  TempDir d;
  const fs::path f = d.path() / "a.txt";
  write_atomic(f, "first version, rather long\n");
  EXPECT_EQ(slurp(f), "first version, rather long\n");
  write_atomic(f, "second\n", /*sync=*/true);
  EXPECT_EQ(slurp(f), "second\n");  // replaced whole, not overwritten in place (no tail of the first)
  const std::string binary("a\0b\xff", 4);
  write_atomic(f, binary);
  EXPECT_EQ(slurp(f), binary);
  EXPECT_TRUE(tmp_files(d.path()).empty());
  EXPECT_EQ(std::distance(fs::directory_iterator(d.path()), fs::directory_iterator{}), 1);
}

// Atomic replacement means a new file is renamed over the old name: a reader
// that opened the old file keeps reading the complete old content. A write that
// truncates and rewrites in place would hand that reader the new (or half)
// content.
TEST(Output, WriteAtomicDoesNotDisturbAReaderOfTheOldFile) {
  TempDir d;
  const fs::path f = d.path() / "frame.vtp";
  const std::string old_text(100000, 'o');
  write_atomic(f, old_text);
  std::ifstream reader(f, std::ios::binary);
  ASSERT_TRUE(reader);
  char first[10];
  reader.read(first, sizeof first);
  write_atomic(f, std::string(50, 'n'));
  std::stringstream rest;
  rest << reader.rdbuf();
  EXPECT_EQ(std::string(first, 10) + rest.str(), old_text);
  EXPECT_EQ(slurp(f), std::string(50, 'n'));
}

TEST(Output, WriteAtomicIntoMissingDirectoryThrowsIoErrorNamingThePath) {
  TempDir d;
  const fs::path f = d.path() / "no_such_dir" / "summary.json";
  try {
    write_atomic(f, "{}");
    ADD_FAILURE() << "no exception";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(f.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("No such file or directory"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(d.path() / "no_such_dir"));
}

// When the final rename fails (the target is a directory), the temporary is
// removed and the error names the target.
TEST(Output, WriteAtomicFailedRenameLeavesNoTmp) {
  TempDir d;
  const fs::path f = d.path() / "frames";
  fs::create_directories(f / "inside");
  try {
    write_atomic(f, "x");
    ADD_FAILURE() << "no exception";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(f.string()), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::is_directory(f / "inside"));
  EXPECT_TRUE(tmp_files(d.path()).empty());
}

// ---- .vtp ---------------------------------------------------------------------------

struct VtpArray {
  std::string type, name;
  int components = 1;
  std::size_t offset = 0;
};

struct Vtp {
  std::string header;  // everything before the '_' that starts the raw data
  std::string blob;    // the raw appended data
  std::vector<VtpArray> arrays;
};

// Checks the XML structure of the header (every tag closed in order, the raw
// block inside <AppendedData>, the file ending in </VTKFile>) and splits it.
Vtp parse_vtp(const std::string& s) {
  Vtp v;
  const std::string open = "<AppendedData encoding=\"raw\">";
  const std::string tail = "\n  </AppendedData>\n</VTKFile>\n";
  const auto at = s.find(open);
  EXPECT_NE(at, std::string::npos) << "no raw AppendedData";
  if (at == std::string::npos) return v;
  const auto us = s.find('_', at + open.size());
  EXPECT_NE(us, std::string::npos);
  EXPECT_EQ(s.substr(at + open.size(), us - at - open.size()).find_first_not_of(" \n"), std::string::npos)
      << "only whitespace may precede the '_' marker";
  EXPECT_GE(s.size(), us + 1 + tail.size());
  EXPECT_EQ(s.substr(s.size() - tail.size()), tail);
  v.header = s.substr(0, us);
  v.blob = s.substr(us + 1, s.size() - tail.size() - us - 1);

  EXPECT_EQ(v.header.rfind("<?xml version=\"1.0\"?>\n", 0), 0u);
  // tag balance over the header: the open stack must end as VTKFile > AppendedData
  std::vector<std::string> stack;
  const std::regex tag(R"(<(/?)([A-Za-z]+)([^<>]*?)(/?)>)");
  for (auto it = std::sregex_iterator(v.header.begin(), v.header.end(), tag); it != std::sregex_iterator(); ++it) {
    const auto& m = *it;
    const std::string name = m[2];
    if (m[1] == "/") {
      EXPECT_FALSE(stack.empty()) << "stray </" << name << ">";
      if (stack.empty()) continue;
      EXPECT_EQ(stack.back(), name) << "tags closed out of order";
      stack.pop_back();
    } else if (m[4] != "/") {
      stack.push_back(name);
    }
  }
  EXPECT_EQ(stack, (std::vector<std::string>{"VTKFile", "AppendedData"}));

  const std::regex da(
      R"re(<DataArray type="(\w+)" Name="(\w+)"(?: NumberOfComponents="(\d+)")? format="appended" offset="(\d+)"/>)re");
  for (auto it = std::sregex_iterator(v.header.begin(), v.header.end(), da); it != std::sregex_iterator(); ++it) {
    VtpArray a;
    a.type = (*it)[1];
    a.name = (*it)[2];
    a.components = (*it)[3].matched ? std::stoi((*it)[3]) : 1;
    a.offset = std::stoul((*it)[4]);
    v.arrays.push_back(a);
  }
  return v;
}

const VtpArray* find_array(const Vtp& v, const std::string& name) {
  for (const auto& a : v.arrays)
    if (a.name == name) return &a;
  return nullptr;
}

// One appended array: a UInt64 byte count (header_type="UInt64"), then the values.
template <class T>
std::vector<T> decode(const Vtp& v, const std::string& name) {
  const VtpArray* a = find_array(v, name);
  EXPECT_NE(a, nullptr) << "no DataArray " << name;
  if (!a || a->offset + 8 > v.blob.size()) return {};
  std::uint64_t bytes;
  std::memcpy(&bytes, v.blob.data() + a->offset, 8);
  EXPECT_EQ(bytes % sizeof(T), 0u);
  EXPECT_LE(a->offset + 8 + bytes, v.blob.size()) << name << " runs past the appended block";
  if (a->offset + 8 + bytes > v.blob.size()) return {};
  std::vector<T> out(bytes / sizeof(T));
  std::memcpy(out.data(), v.blob.data() + a->offset + 8, bytes);
  return out;
}

ParticleStore three_particles() {
  ParticleStore p;
  // values with no short decimal form, so any rounding through text shows
  p.add(0.1, 0.2 / 3.0, std::sqrt(2.0) * 1e-3, 0.002, 922.0);
  p.add(1.7999999999999998, 0.012999, 0.049, 0.002, 922.0);
  p.add(-0.0, 1e-300, 0.025, 0.0015, 922.0);
  const double v[3][3] = {{1.0 / 3.0, -2.5, 1e-17}, {0.0, std::nextafter(1.0, 2.0), -9.81}, {-1e300, 4.0, -0.0}};
  for (std::size_t i = 0; i < 3; ++i) {
    p.vx[i] = v[i][0];
    p.vy[i] = v[i][1];
    p.vz[i] = v[i][2];
    p.wx[i] = 10.0 * i + 1;
    p.wy[i] = 10.0 * i + 2;
    p.wz[i] = 10.0 * i + 3;
    p.fx[i] = -1.0 * i;
    p.fy[i] = -2.0 * i;
    p.fz[i] = -3.0 * i;
  }
  return p;
}

TEST(Output, VtpOfThreeParticlesDecodesExactly) {
  const ParticleStore p = three_particles();
  const Vtp v = parse_vtp(vtp_particles(p));
  EXPECT_NE(v.header.find("<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"),
            std::string::npos);
  EXPECT_NE(v.header.find("NumberOfPoints=\"3\""), std::string::npos);
  EXPECT_NE(v.header.find("NumberOfVerts=\"3\""), std::string::npos);

  // every array is in the block, back to back, and the block holds nothing else
  ASSERT_EQ(v.arrays.size(), 8u);  // id radius velocity omega force Points connectivity offsets
  std::size_t used = 0;
  for (const auto& a : v.arrays) {
    std::uint64_t bytes = 0;
    ASSERT_LE(a.offset + 8, v.blob.size()) << a.name;
    std::memcpy(&bytes, v.blob.data() + a.offset, 8);
    const std::size_t size = (a.type == "Float64" || a.type == "Int64") ? 8 : 0;
    ASSERT_EQ(size, 8u) << a.name << " has type " << a.type;
    EXPECT_EQ(bytes, 3u * a.components * size) << a.name;
    used += 8 + bytes;
  }
  EXPECT_EQ(used, v.blob.size());

  const auto pts = decode<double>(v, "Points");
  const auto vel = decode<double>(v, "velocity");
  const auto om = decode<double>(v, "omega");
  const auto f = decode<double>(v, "force");
  const auto rad = decode<double>(v, "radius");
  const auto id = decode<std::int64_t>(v, "id");
  ASSERT_EQ(pts.size(), 9u);
  ASSERT_EQ(vel.size(), 9u);
  ASSERT_EQ(om.size(), 9u);
  ASSERT_EQ(f.size(), 9u);
  ASSERT_EQ(rad.size(), 3u);
  ASSERT_EQ(id.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    // bitwise: memcmp also tells -0.0 from 0.0
    const double want_x[3] = {p.x[i], p.y[i], p.z[i]};
    const double want_v[3] = {p.vx[i], p.vy[i], p.vz[i]};
    EXPECT_EQ(std::memcmp(&pts[3 * i], want_x, sizeof want_x), 0) << "position of particle " << i;
    EXPECT_EQ(std::memcmp(&vel[3 * i], want_v, sizeof want_v), 0) << "velocity of particle " << i;
    EXPECT_EQ(om[3 * i + 2], p.wz[i]);
    EXPECT_EQ(f[3 * i + 1], p.fy[i]);
    EXPECT_EQ(rad[i], p.radius[i]);
    EXPECT_EQ(id[i], p.id[i]);
  }
  // one vertex cell per point: connectivity 0 1 2, offsets 1 2 3
  EXPECT_EQ(decode<std::int64_t>(v, "connectivity"), (std::vector<std::int64_t>{0, 1, 2}));
  EXPECT_EQ(decode<std::int64_t>(v, "offsets"), (std::vector<std::int64_t>{1, 2, 3}));
  const VtpArray* velocity = find_array(v, "velocity");
  ASSERT_NE(velocity, nullptr);
  EXPECT_EQ(velocity->components, 3);
}

// A frame reflects the store at the time it is written, after a re-sort too
// (ids travel with the particles).
TEST(Output, VtpFollowsAPermutation) {
  ParticleStore p = three_particles();
  const std::int32_t order[3] = {2, 0, 1};
  p.permute(order);
  const Vtp v = parse_vtp(vtp_particles(p));
  EXPECT_EQ(decode<std::int64_t>(v, "id"), (std::vector<std::int64_t>{2, 0, 1}));
  const auto pts = decode<double>(v, "Points");
  ASSERT_EQ(pts.size(), 9u);
  EXPECT_EQ(pts[3], 0.1);  // particle id 0 now at index 1
}

// ---- .pvd ---------------------------------------------------------------------------

TEST(Output, PvdListsTheFramesInOrder) {
  TempDir d;
  const fs::path f = d.path() / "particles.pvd";
  PvdSeries pvd(f);
  const double times[] = {0.0, 0.05, 0.1, 0.15000000000000002};
  for (std::size_t k = 0; k < 4; ++k) {
    pvd.add(times[k], "frames/particles_00000" + std::to_string(k) + ".vtp");
    // rewritten whole after every frame: the file always lists k + 1 frames
    const std::string text = slurp(f);
    const std::regex ds(R"re(<DataSet timestep="([^"]*)" group="" part="0" file="([^"]*)"/>)re");
    std::vector<std::pair<double, std::string>> got;
    for (auto it = std::sregex_iterator(text.begin(), text.end(), ds); it != std::sregex_iterator(); ++it)
      got.emplace_back(std::stod((*it)[1]), (*it)[2]);
    ASSERT_EQ(got.size(), k + 1);
    for (std::size_t j = 0; j <= k; ++j) {
      EXPECT_NEAR(got[j].first, times[j], 1e-9 * std::max(1.0, times[j]));  // "{:.9g}" in output.cpp
      EXPECT_EQ(got[j].second, "frames/particles_00000" + std::to_string(j) + ".vtp");
    }
    EXPECT_EQ(text.rfind("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\"", 0), 0u);
    EXPECT_NE(text.find("  </Collection>\n</VTKFile>\n"), std::string::npos);
  }
  EXPECT_EQ(pvd.size(), 4u);
  EXPECT_TRUE(tmp_files(d.path()).empty());
}

// ---- CSV ----------------------------------------------------------------------------

std::vector<std::string> lines_of(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string l; std::getline(ss, l);) out.push_back(l);
  return out;
}

TEST(Output, CsvSeriesRewritesTheWholeFile) {
  TempDir d;
  const fs::path f = d.path() / "series.csv";
  CsvSeries csv(f, {"time", "kinetic_energy", "pair_contacts"});
  csv.flush();
  EXPECT_EQ(slurp(f), "time,kinetic_energy,pair_contacts\n");  // header even with no rows
  csv.add_row({0.0, 1.0 / 3.0, 0});
  csv.add_row({0.005, 1.25e-7, 42});
  csv.flush();
  csv.add_row({0.01, -2.0, 7});
  csv.flush();
  const auto lines = lines_of(slurp(f));
  ASSERT_EQ(lines.size(), 4u) << "header + 3 rows, each once (rewritten, not appended)";
  EXPECT_EQ(lines[0], "time,kinetic_energy,pair_contacts");
  EXPECT_EQ(lines[1], "0,0.3333333333,0");  // "{:.10g}" in output.cpp
  EXPECT_EQ(lines[2], "0.005,1.25e-07,42");
  EXPECT_EQ(lines[3], "0.01,-2,7");
  EXPECT_EQ(csv.rows(), 3u);
  EXPECT_TRUE(tmp_files(d.path()).empty());
}

// Integers keep every digit (a step past 1e10 is still the step), other values
// 10 significant digits; an integer-valued double past 2^53 is not an exact
// count any more and goes the general way.
TEST(Output, CsvSeriesWritesIntegersWholeAndTheRestTo10Digits) {
  TempDir d;
  const fs::path f = d.path() / "series.csv";
  CsvSeries csv(f, {"time", "step", "x"});
  csv.add_row({25000.0125, 12345678901234.0, -3.0});
  csv.add_row({1e20, 9999999999.0, -0.0});
  csv.flush();
  const auto lines = lines_of(slurp(f));
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[1], "25000.0125,12345678901234,-3");
  EXPECT_EQ(lines[2], "1e+20,9999999999,-0");
}

TEST(Output, CsvSeriesRefusesARowWithTheWrongColumnCount) {
  TempDir d;
  const fs::path f = d.path() / "series.csv";
  CsvSeries csv(f, {"a", "b", "c"});
  csv.add_row({1, 2, 3});
  EXPECT_THROW(csv.add_row({1, 2}), std::logic_error);
  EXPECT_THROW(csv.add_row({1, 2, 3, 4}), std::logic_error);
  EXPECT_THROW(csv.add_row({}), std::logic_error);
  EXPECT_EQ(csv.rows(), 1u);  // the refused rows left nothing behind
  csv.flush();
  EXPECT_EQ(slurp(f), "a,b,c\n1,2,3\n");
}

TEST(Output, CsvSeriesFlushIntoMissingDirectoryThrowsIoError) {
  TempDir d;
  CsvSeries csv(d.path() / "gone" / "series.csv", {"t"});
  csv.add_row({1});
  EXPECT_THROW(csv.flush(), IoError);
}

}  // namespace
}  // namespace slugflow
