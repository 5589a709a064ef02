// libFuzzer target over the scene parser: TOML text -> Scene or SceneError.
// Anything else — another exception, a crash, a sanitizer report (ASan, UBSan),
// a hang or an allocation past -rss_limit_mb — is a finding. The input is also
// tried once with a --set override taken from its first line, so the override
// path parser (split_path, parent_table) is fuzzed too.
//
//   cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DSLUGFLOW_FUZZ=ON
//   cmake --build build-fuzz --target fuzz_scene
//   build-fuzz/fuzz/fuzz_scene -max_total_time=60 build-fuzz/fuzz/corpus
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <vector>

#include "engine/builtin_scenes.hpp"
#include "engine/scene.hpp"

namespace {

void load(const std::string& text, const std::vector<std::string>& overrides) {
  try {
    const slugflow::Scene s = slugflow::load_scene_from_string(text, "fuzz.toml", overrides);
    (void)s.particle_count();
  } catch (const slugflow::SceneError&) {
    // the documented refusal: fine
  } catch (const std::exception& e) {
    std::fprintf(stderr, "finding: load_scene_from_string threw %s instead of SceneError\n", e.what());
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  load(text, {});
  // The first line as an override of the built-in channel's keys: "key=value".
  const auto nl = text.find('\n');
  const std::string first = text.substr(0, nl == std::string::npos ? std::min<std::size_t>(text.size(), 200)
                                                                   : std::min<std::size_t>(nl, 200));
  if (first.find('=') != std::string::npos) {
    static const std::string pile = [] {  // scenes/pile.toml, compiled in
      for (const auto& b : slugflow::builtin_scenes)
        if (b.name == "pile") return std::string(b.text);
      std::abort();
    }();
    load(pile, {first});
  }
  return 0;
}
