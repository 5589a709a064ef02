#pragma once
// Checkpoints of a run (issue 6 items 1–3): everything the time loop needs to
// continue bitwise identically, in one versioned, checksummed binary file.
//
// File layout (little-endian, native doubles; a checkpoint is read back on the
// machine family that wrote it):
//   "SLUGCKPT"                 8 bytes magic
//   u32 format version         kCheckpointVersion
//   u32 0                      reserved
//   u64 scene hash             FNV-1a 64 of the resolved scene text
//   u64 payload size           bytes after this header
//   u64 payload checksum       FNV-1a 64 of the payload
//   payload                    the resolved scene text, then every object's serialize()
//
// Objects take part through a member `template <class Ar> void serialize(Ar& ar)`
// that calls ar(member) for each member; the same function reads and writes,
// so the two directions cannot drift apart. Archives handle arithmetic values,
// trivially copyable structs, strings, std::array and std::vector (length
// prefix, then raw bytes when the element is trivially copyable).
#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace slugflow {

class DemSystem;
class CoupledSystem;
class SlugTracker;
class CsvSeries;
class PvdSeries;
class ParticleStore;

// A checkpoint that cannot be used: truncated, corrupt, another version or
// another scene. The message names the path and what is wrong.
struct CheckpointError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// 2: the coupling's phase clocks moved into PhaseTimes; 3: the half neighbour
// list; 4: the list without its kind (the scene's); 5: the gas step's stats
// (in CouplingStats) count SIP factorisations; 6: the half list's partner
// index is no longer stored (its crossing entries derive from the list); 7:
// the gas solver's SIP factors and their age (gas.refactor_interval); 8: the
// coupling's copy tuner and its count of streamed-copy steps; 9: CouplingStats
// counts the porosity samples held at gas.min_porosity and the largest shift
inline constexpr std::uint32_t kCheckpointVersion = 9;

// FNV-1a, 64 bit (Fowler–Noll–Vo): one xor and one multiply per byte. Not
// cryptographic; it catches torn writes and flipped bits, which is its job here.
std::uint64_t fnv1a64(std::string_view bytes, std::uint64_t h = 0xcbf29ce484222325ull);

template <class T>
struct is_std_vector : std::false_type {};
template <class T, class A>
struct is_std_vector<std::vector<T, A>> : std::true_type {};
template <class T>
struct is_std_array : std::false_type {};
template <class T, std::size_t N>
struct is_std_array<std::array<T, N>> : std::true_type {};

class CheckpointWriter {
 public:
  template <class T>
  void operator()(T& v) {
    if constexpr (requires { v.serialize(*this); }) {
      v.serialize(*this);
    } else if constexpr (std::is_same_v<T, std::string>) {
      size(v.size());
      raw(v.data(), v.size());
    } else if constexpr (is_std_vector<T>::value) {
      size(v.size());
      using E = typename T::value_type;
      if constexpr (std::is_trivially_copyable_v<E> && !requires(E & e) { e.serialize(*this); })
        raw(v.data(), v.size() * sizeof(E));
      else
        for (auto& e : v) (*this)(e);
    } else if constexpr (is_std_array<T>::value) {
      for (auto& e : v) (*this)(e);
    } else {
      static_assert(std::is_trivially_copyable_v<T>, "no serialize() and not trivially copyable");
      raw(&v, sizeof(T));
    }
  }
  std::string& bytes() { return bytes_; }
  // A writer that only counts (encode_checkpoint sizes its buffer first, so
  // that the megabytes are copied once, not once per doubling).
  static CheckpointWriter counter() {
    CheckpointWriter w;
    w.count_only_ = true;
    return w;
  }
  std::size_t counted() const { return counted_; }

 private:
  void size(std::size_t n) {
    const std::uint64_t u = n;
    raw(&u, sizeof u);
  }
  void raw(const void* p, std::size_t n) {
    counted_ += n;
    if (!count_only_) bytes_.append(static_cast<const char*>(p), n);
  }
  std::string bytes_;
  std::size_t counted_ = 0;
  bool count_only_ = false;
};

class CheckpointReader {
 public:
  // `what` names the file in errors.
  CheckpointReader(std::string_view bytes, std::string what) : bytes_(bytes), what_(std::move(what)) {}
  // A part read back whole but inconsistent (a valid checksum does not prove
  // the contents): throws the CheckpointError naming the file.
  [[noreturn]] void fail(const std::string& why) const;

  template <class T>
  void operator()(T& v) {
    if constexpr (requires { v.serialize(*this); }) {
      v.serialize(*this);
    } else if constexpr (std::is_same_v<T, std::string>) {
      const std::size_t n = size(1);
      v.assign(take(n), n);
    } else if constexpr (is_std_vector<T>::value) {
      using E = typename T::value_type;
      if constexpr (std::is_trivially_copyable_v<E> && !requires(E & e) { e.serialize(*this); }) {
        const std::size_t n = size(sizeof(E));
        v.resize(n);
        if (n) std::memcpy(v.data(), take(n * sizeof(E)), n * sizeof(E));
      } else {
        v.resize(size(1));
        for (auto& e : v) (*this)(e);
      }
    } else if constexpr (is_std_array<T>::value) {
      for (auto& e : v) (*this)(e);
    } else {
      static_assert(std::is_trivially_copyable_v<T>, "no serialize() and not trivially copyable");
      std::memcpy(&v, take(sizeof(T)), sizeof(T));
    }
  }
  std::size_t remaining() const { return bytes_.size() - pos_; }

 private:
  // A length prefix, checked against what is left so that a bad length fails
  // here instead of allocating.
  std::size_t size(std::size_t element_bytes);
  const char* take(std::size_t n);
  std::string_view bytes_;
  std::size_t pos_ = 0;
  std::string what_;
};

// The state of a run's time loop beyond the systems themselves.
struct RunProgress {
  std::uint64_t frames_written = 0;
  double wall_seconds = 0;  // time-loop wall time so far (carried into the resumed run)
  std::int32_t threads = 0;
  template <class Ar>
  void serialize(Ar& ar) {
    ar(frames_written);
    ar(wall_seconds);
    ar(threads);
  }
};

// What a checkpoint holds; coupled and slugs are null for a DEM-only run.
struct CheckpointParts {
  DemSystem* dem = nullptr;
  CoupledSystem* coupled = nullptr;
  SlugTracker* slugs = nullptr;
  CsvSeries* series = nullptr;
  PvdSeries* pvd = nullptr;
  RunProgress* progress = nullptr;
};

// Encodes the parts (header included). `scene_text` is the resolved scene.
std::string encode_checkpoint(const std::string& scene_text, const CheckpointParts& parts);
// Checks header, size, checksum, version and scene, then restores the parts.
// Throws CheckpointError naming `path` and what is wrong; no part is touched
// before the header, size, checksum, version and scene checks have passed.
void decode_checkpoint(std::string_view bytes, const std::filesystem::path& path, const std::string& scene_text,
                       const CheckpointParts& parts);
// The resolved scene text embedded in a checkpoint file (after the header and
// checksum checks); throws CheckpointError.
std::string checkpoint_scene_text(const std::filesystem::path& path);

// Writes DIR/checkpoints/ckpt_<step>.bin atomically (fsync) and removes the
// oldest beyond `keep`. Returns the path and the encoded size.
std::filesystem::path write_checkpoint(const std::filesystem::path& dir, std::int64_t step,
                                       const std::string& scene_text, const CheckpointParts& parts, int keep,
                                       std::size_t* bytes_written = nullptr);
// Checkpoints in DIR/checkpoints, newest (highest step) first.
std::vector<std::filesystem::path> list_checkpoints(const std::filesystem::path& dir);
// Restores the newest checkpoint of DIR that passes every check, falling back
// to older ones; returns its path. Throws CheckpointError listing why each
// candidate was refused (or that there is none). `warnings` gets one line per
// refused file.
std::filesystem::path load_latest_checkpoint(const std::filesystem::path& dir, const std::string& scene_text,
                                             const CheckpointParts& parts, std::vector<std::string>* warnings);
// The particles of the newest checkpoint of DIR whose header, checksum, scene and
// particle part pass the checks, into `out` (true), or false when none does. A
// resumed run builds its DEM system from them instead of inserting the scene's
// particles only to overwrite them (2.2 s of the default slug's set-up);
// load_latest_checkpoint then restores the full state, and its checks and
// warnings decide which checkpoint that is. The neighbour grid is sized from
// the largest radius, which no checkpoint of a run changes.
// `refusal` (when given) gets, if none passes, the refusal load_latest_checkpoint would throw.
bool latest_checkpoint_particles(const std::filesystem::path& dir, const std::string& scene_text, ParticleStore& out,
                                 std::string* refusal = nullptr);

}  // namespace slugflow
