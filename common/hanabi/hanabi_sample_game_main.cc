// hanabi_sample_game: plays one Hanabi game with uniformly random legal moves and prints every
// state as HLE prints it, so a user sees the engine at work.
//
//   hanabi_sample_game [--players N] [--seed S] [--preset NAME]
#include <cstdio>
#include <cstring>
#include <random>
#include <string>

#include "absl/strings/numbers.h"
#include "common/hanabi/hanabi_env.h"

namespace {

constexpr char kUsage[] =
    "usage: hanabi_sample_game [--players N] [--seed S] [--preset NAME]\n"
    "  --players N     2 to 5 (default 2)\n"
    "  --seed S        dealing and move-choice seed (default 1)\n"
    "  --preset NAME   Hanabi-Full (default), Hanabi-Small or Hanabi-Very-Small\n";

int Fail(const std::string& message) {
  std::fprintf(stderr, "hanabi_sample_game: %s\n\n%s", message.c_str(), kUsage);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  int players = 2;
  int64_t seed = 1;
  std::string preset = "Hanabi-Full";
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (i + 1 >= argc) return Fail("flag " + flag + " needs a value");
    const std::string value = argv[++i];
    if (flag == "--players") {
      if (!absl::SimpleAtoi(value, &players)) return Fail("--players is not a number: " + value);
    } else if (flag == "--seed") {
      if (!absl::SimpleAtoi(value, &seed)) return Fail("--seed is not a number: " + value);
    } else if (flag == "--preset") {
      preset = value;
    } else {
      return Fail("unknown flag " + flag);
    }
  }
  auto params = hanabi::GameParameters::FromPreset(preset, players);
  if (!params.ok()) return Fail(std::string(params.status().message()));
  params->seed = seed;
  hanabi::HanabiEnvOptions options;
  options.params = *params;
  options.max_episode_length = 0;
  auto env = hanabi::HanabiEnv::Create(options);
  if (!env.ok()) return Fail(std::string(env.status().message()));
  hanabi::HanabiEnv& e = **env;
  std::mt19937 policy(static_cast<uint32_t>(seed));
  e.Reset();
  while (!e.Terminal()) {
    std::printf("%s\n", e.state().ToString().c_str());
    const uint64_t legal = e.state().LegalMoves();
    const int n = __builtin_popcountll(legal);
    int pick = static_cast<int>(policy() % n);
    uint64_t bits = legal;
    while (pick-- > 0) bits &= bits - 1;
    const int move = __builtin_ctzll(bits);
    std::printf("\nplayer %d: %s\n\n", e.CurrentPlayer(), e.game().MoveString(move).c_str());
    if (auto s = e.Step(move, move); !s.ok()) return Fail(std::string(s.message()));
  }
  std::printf("%s\n\ngame over after %d moves: score %d\n", e.state().ToString().c_str(),
              e.StepCount(), e.Score());
  return 0;
}
