#include "tests/fuzz/fuzz_support.h"

#include <stdlib.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"

namespace hanabi::fuzz {

const std::vector<FuzzGame>& FuzzGames() {
  static const std::vector<FuzzGame>* games = [] {
    auto* out = new std::vector<FuzzGame>();
    for (const char* name : {"sad_aux_2p", "iql_3p", "matrix_sad"}) {
      const std::string path =
          absl::StrCat(HANABI_SOURCE_DIR, "/deploy/configs/", name, ".textproto");
      auto config = ResolveRunConfig(path, {"model.hidden_size=16"});
      CheckOk(config.status(), path);
      auto shape = SequenceShapeOf(*config);
      CheckOk(shape.status(), path);
      auto env = CreateEnvironment(config->game(), 1);
      CheckOk(env.status(), path);
      out->push_back(FuzzGame{name, *std::move(config), *shape, *std::move(env)});
    }
    return out;
  }();
  return *games;
}

const std::string& ScratchDir() {
  static const std::string* dir = [] {
    std::string pattern = (std::filesystem::temp_directory_path() / "hanabi-fuzz-XXXXXX").string();
    Check(mkdtemp(pattern.data()) != nullptr, "mkdtemp");
    auto* out = new std::string(pattern);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(ScratchDir(), ec);
    });
    return out;
  }();
  return *dir;
}

void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  Check(out.good(), absl::StrCat("writing ", path));
}

void Check(bool condition, const std::string& what) {
  if (condition) return;
  std::fprintf(stderr, "fuzz property broken: %s\n", what.c_str());
  std::abort();
}

void CheckOk(const absl::Status& status, const std::string& what) {
  Check(status.ok(), absl::StrCat(what, ": ", status.ToString()));
}

}  // namespace hanabi::fuzz
