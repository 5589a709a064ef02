#include "engine/checkpoint.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <fstream>
#include <sstream>

#include "engine/coupling/coupled.hpp"
#include "engine/dem.hpp"
#include "engine/output.hpp"
#include "engine/particles.hpp"
#include "engine/scene.hpp"
#include "engine/slug_diagnostics.hpp"

namespace slugflow {

namespace {

constexpr char kMagic[8] = {'S', 'L', 'U', 'G', 'C', 'K', 'P', 'T'};

// CouplingStats (with the gas's SimpleStats and SolveStats inside) and
// PhaseTimes are saved as raw bytes: a change of their layout reads an older
// checkpoint as garbage ("damaged") unless kCheckpointVersion changes with it
// (62125b3 grew CouplingStats without; 2e37016 bumped it). Their sizes at version 9:
static_assert(kCheckpointVersion != 9 || (sizeof(CouplingStats) == 136 && sizeof(gas::SimpleStats) == 96 &&
                                          sizeof(gas::SolveStats) == 32 && sizeof(PhaseTimes) == 72),
              "a struct saved as raw bytes changed its layout: bump kCheckpointVersion and these sizes");

struct Header {
  char magic[8];
  std::uint32_t version;
  std::uint32_t reserved;
  std::uint64_t scene_hash;
  std::uint64_t payload_size;
  std::uint64_t checksum;
};
static_assert(sizeof(Header) == 40, "the header is read and written as raw bytes");

// One order for writing and reading; a part that is absent in a DEM-only run
// is absent from the file too (the scene, checked by hash, says which).
template <class Ar>
void visit_parts(Ar& ar, const CheckpointParts& p) {
  ar(*p.progress);
  ar(*p.dem);
  if (p.coupled) ar(*p.coupled);
  if (p.slugs) ar(*p.slugs);
  ar(*p.series);
  ar(*p.pvd);
}

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw CheckpointError(fmt::format("{}: cannot open checkpoint", path.string()));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Header checks shared by decode and checkpoint_scene_text; returns the payload.
std::string_view checked_payload(std::string_view bytes, const std::filesystem::path& path, Header& h) {
  const std::string where = path.string();
  if (bytes.size() < sizeof(Header))
    throw CheckpointError(fmt::format("{}: truncated checkpoint ({} bytes, the header alone is {})", where,
                                      bytes.size(), sizeof(Header)));
  std::memcpy(&h, bytes.data(), sizeof h);
  if (std::memcmp(h.magic, kMagic, sizeof kMagic) != 0)
    throw CheckpointError(fmt::format("{}: not a slugflow checkpoint (bad magic)", where));
  if (h.version != kCheckpointVersion)
    throw CheckpointError(fmt::format("{}: checkpoint format version {}, this build reads version {}", where, h.version,
                                      kCheckpointVersion));
  const std::uint64_t have = bytes.size() - sizeof(Header);
  if (have != h.payload_size)
    throw CheckpointError(fmt::format("{}: truncated or padded checkpoint: payload is {} bytes, the header says {}",
                                      where, have, h.payload_size));
  const std::string_view payload = bytes.substr(sizeof(Header));
  const std::uint64_t sum = fnv1a64(payload);
  if (sum != h.checksum)
    throw CheckpointError(
        fmt::format("{}: corrupt checkpoint: checksum {:016x}, the header says {:016x}", where, sum, h.checksum));
  return payload;
}

// A slugflow checkpoint of another format version: another build's (its magic
// and version readable, the version not this build's).
bool of_another_format(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  Header h{};
  if (!in.read(reinterpret_cast<char*>(&h), sizeof h)) return false;
  return std::memcmp(h.magic, kMagic, sizeof kMagic) == 0 && h.version != kCheckpointVersion;
}

std::int64_t step_of(const std::filesystem::path& p) {
  const std::string s = p.stem().string();  // ckpt_000000001234
  return std::stoll(s.substr(5));
}

}  // namespace

std::uint64_t fnv1a64(std::string_view bytes, std::uint64_t h) {
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  return h;
}

void CheckpointReader::fail(const std::string& why) const {
  throw CheckpointError(fmt::format("{}: damaged checkpoint: {}", what_, why));
}

std::size_t CheckpointReader::size(std::size_t element_bytes) {
  std::uint64_t n;
  std::memcpy(&n, take(sizeof n), sizeof n);
  if (element_bytes > 0 && n > remaining() / element_bytes)
    throw CheckpointError(fmt::format("{}: damaged checkpoint: a length of {} elements exceeds the {} bytes left",
                                      what_, n, remaining()));
  return static_cast<std::size_t>(n);
}

const char* CheckpointReader::take(std::size_t n) {
  if (n > remaining())
    throw CheckpointError(
        fmt::format("{}: damaged checkpoint: {} bytes wanted, {} left in the payload", what_, n, remaining()));
  const char* p = bytes_.data() + pos_;
  pos_ += n;
  return p;
}

std::string encode_checkpoint(const std::string& scene_text, const CheckpointParts& parts) {
  std::string text = scene_text;
  auto payload = [&](CheckpointWriter& w) {
    w(text);
    visit_parts(w, parts);
  };
  CheckpointWriter count = CheckpointWriter::counter();
  payload(count);
  // One buffer, header first (patched below), payload after it.
  CheckpointWriter w;
  w.bytes().reserve(sizeof(Header) + count.counted());
  w.bytes().resize(sizeof(Header));
  payload(w);
  const std::string_view body = std::string_view(w.bytes()).substr(sizeof(Header));
  Header h{};
  std::memcpy(h.magic, kMagic, sizeof kMagic);
  h.version = kCheckpointVersion;
  h.scene_hash = fnv1a64(scene_text);
  h.payload_size = body.size();
  h.checksum = fnv1a64(body);
  std::memcpy(w.bytes().data(), &h, sizeof h);
  return std::move(w.bytes());
}

namespace {
// After the header and scene checks: a reader at the first part.
CheckpointReader scene_checked_reader(std::string_view bytes, const std::filesystem::path& path,
                                      const std::string& scene_text) {
  Header h;
  const std::string_view payload = checked_payload(bytes, path, h);
  CheckpointReader r(payload, path.string());
  std::string text;
  r(text);
  // The same scene, or the same but for its end time (a run continued past
  // its end: --until); the hash is a quick first check of the exact text.
  const bool same_hash = h.scene_hash == fnv1a64(scene_text);
  if (!(same_hash && text == scene_text)) {
    const std::string difference = scene_difference_but_end_time(text, scene_text, "the checkpoint", "this scene");
    if (!difference.empty())
      throw CheckpointError(
          fmt::format("{}: checkpoint of another scene ({}; only time.end may differ)", path.string(), difference));
  }
  return r;
}
}  // namespace

void decode_checkpoint(std::string_view bytes, const std::filesystem::path& path, const std::string& scene_text,
                       const CheckpointParts& parts) {
  CheckpointReader r = scene_checked_reader(bytes, path, scene_text);
  visit_parts(r, parts);
  if (r.remaining() != 0)
    throw CheckpointError(fmt::format("{}: {} bytes left over after the last part (written by another build?)",
                                      path.string(), r.remaining()));
}

std::string checkpoint_scene_text(const std::filesystem::path& path) {
  const std::string bytes = read_file(path);
  Header h;
  CheckpointReader r(checked_payload(bytes, path, h), path.string());
  std::string text;
  r(text);
  return text;
}

std::vector<std::filesystem::path> list_checkpoints(const std::filesystem::path& dir) {
  std::vector<std::filesystem::path> out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir / "checkpoints", ec)) {
    const std::string name = e.path().filename().string();
    // ckpt_ and the step in 12 digits or more (write_checkpoint's {:012d}: 13 from step 1e12 on), .bin
    if (name.size() >= 5 + 12 + 4 && name.size() <= 5 + 18 + 4 && name.rfind("ckpt_", 0) == 0 &&
        e.path().extension() == ".bin" &&
        std::all_of(name.begin() + 5, name.end() - 4, [](char c) { return c >= '0' && c <= '9'; }))
      out.push_back(e.path());
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return step_of(a) > step_of(b); });
  return out;
}

std::filesystem::path write_checkpoint(const std::filesystem::path& dir, std::int64_t step,
                                       const std::string& scene_text, const CheckpointParts& parts, int keep,
                                       std::size_t* bytes_written) {
  const std::filesystem::path cdir = dir / "checkpoints";
  std::error_code ec;
  std::filesystem::create_directories(cdir, ec);
  if (ec) throw IoError(fmt::format("cannot create {}: {}", cdir.string(), ec.message()));
  const std::string bytes = encode_checkpoint(scene_text, parts);
  const std::filesystem::path path = cdir / fmt::format("ckpt_{:012d}.bin", step);
  write_atomic(path, bytes, /*sync=*/true);
  if (bytes_written) *bytes_written = bytes.size();
  // The rename is durable once the directory is synced (a crash of the
  // process alone never loses it; a power cut could without this).
  if (const int fd = ::open(cdir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); fd >= 0) {
    const int rc = ::fsync(fd);
    const int err = errno;
    ::close(fd);
    if (rc != 0) throw IoError(fmt::format("cannot sync directory {}: {}", cdir.string(), std::strerror(err)));
  }
  // Only after the new one is durable: drop the checkpoints of later steps
  // (left by a trajectory this run abandoned: a resume that fell back past a
  // corrupt newest one; kept, they would count towards `keep` and push out the
  // good older ones, and be refused again at every resume), then the oldest
  // beyond `keep`. (list_checkpoints: newest first.) Checkpoints of another
  // format version are another build's (bisecting between builds in one DIR):
  // neither removed nor counted.
  std::vector<std::filesystem::path> all = list_checkpoints(dir);
  std::erase_if(all, [&](const std::filesystem::path& p) { return p != path && of_another_format(p); });
  std::erase_if(all, [&](const std::filesystem::path& p) {
    if (step_of(p) <= step) return false;
    std::filesystem::remove(p, ec);
    return true;
  });
  for (std::size_t i = static_cast<std::size_t>(std::max(keep, 1)); i < all.size(); ++i)
    std::filesystem::remove(all[i], ec);
  return path;
}

namespace {
// Why no checkpoint of DIR serves: none there, or each file's reason (`why`).
std::string no_checkpoint_refusal(const std::filesystem::path& dir, bool none, const std::string& why) {
  return none ? fmt::format("{}: no checkpoint to resume from (no checkpoints/ckpt_*.bin)", dir.string())
              : fmt::format("{}: no usable checkpoint:{}", dir.string(), why);
}
}  // namespace

std::filesystem::path load_latest_checkpoint(const std::filesystem::path& dir, const std::string& scene_text,
                                             const CheckpointParts& parts, std::vector<std::string>* warnings) {
  const auto all = list_checkpoints(dir);
  if (all.empty()) throw CheckpointError(no_checkpoint_refusal(dir, true, ""));
  std::string why;
  for (const auto& p : all) {
    try {
      decode_checkpoint(read_file(p), p, scene_text, parts);
      return p;
    } catch (const CheckpointError& e) {
      if (warnings) warnings->push_back(e.what());
      why += fmt::format("\n  {}", e.what());
    }
  }
  throw CheckpointError(no_checkpoint_refusal(dir, false, why));
}

bool latest_checkpoint_particles(const std::filesystem::path& dir, const std::string& scene_text, ParticleStore& out,
                                 std::string* refusal) {
  const auto all = list_checkpoints(dir);
  std::string why;
  for (const auto& p : all) {
    try {
      const std::string bytes = read_file(p);
      CheckpointReader r = scene_checked_reader(bytes, p, scene_text);
      RunProgress progress;  // the parts in visit_parts' order: the progress, then the DEM system's particles
      r(progress);
      r(out);
      return true;
    } catch (const CheckpointError& e) {
      why += fmt::format("\n  {}", e.what());
    }
  }
  if (refusal) *refusal = no_checkpoint_refusal(dir, all.empty(), why);  // what load_latest_checkpoint would say
  return false;
}

}  // namespace slugflow
