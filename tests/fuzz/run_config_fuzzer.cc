// Fuzzes the run config every service reads: the text format, then overrides, then
// validation. The input is the config's text, then optionally a line "%%" and one
// "path.to.field=value" override per line. A config that validates must give its game's
// environment, shape, identity and network options, and a game of it must play to its end
// (actions chosen from the input's bytes), so validation lets nothing through that the
// engine or the network builder cannot take.
#include <cstdint>
#include <string>
#include <vector>

#include "absl/strings/str_split.h"
#include "common/model/net_options.h"
#include "common/wire/run_config.h"
#include "tests/fuzz/fuzz_support.h"

namespace hanabi::fuzz {
namespace {

void PlayOneGame(const hanabi_sad::RunConfig& config, const std::string& choices) {
  auto env = CreateEnvironment(config.game(), 1);
  CheckOk(env.status(), "a validated config's environment");
  Environment& e = **env;
  std::vector<float> obs(static_cast<size_t>(e.ObservationSize()));
  std::vector<uint64_t> packed(static_cast<size_t>(e.PackedObservationWords()));
  e.Reset();
  size_t at = 0;
  for (int step = 0; !e.Terminal(); ++step) {
    Check(step <= e.MaxEpisodeLength(), "a game runs past its maximum length");
    const int player = e.CurrentPlayer();
    e.WriteObservation(player, absl::MakeSpan(obs));
    e.WritePackedObservation(player, absl::MakeSpan(packed));
    const uint64_t legal = e.LegalActions(player);
    Check(legal != 0, "no legal action in a running game");
    // The choice-th legal action, counting round the legal set.
    const int choice = choices.empty() ? 0 : static_cast<uint8_t>(choices[at++ % choices.size()]);
    const int count = __builtin_popcountll(legal);
    int pick = choice % count;
    int action = 0;
    for (uint64_t rest = legal;; rest &= rest - 1) {
      action = __builtin_ctzll(rest);
      if (pick-- == 0) break;
    }
    CheckOk(e.Step(action, action), "a legal action");
  }
  Check(e.Score() >= 0 && e.Score() <= e.MaxScore(), "a score outside [0, max]");
}

void Run(const uint8_t* data, size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  const size_t split = input.find("\n%%\n");
  auto config = ParseRunConfig(input.substr(0, split), "fuzz input");
  if (!config.ok()) return;
  if (split != std::string::npos) {
    for (absl::string_view line : absl::StrSplit(input.substr(split + 4), '\n')) {
      if (!line.empty()) (void)ApplyOverride(std::string(line), &*config);
    }
  }
  if (!ValidateRunConfig(*config).ok()) return;
  CheckOk(ShapeOf(config->game()).status(), "a validated config's game shape");
  CheckOk(SequenceShapeOf(*config).status(), "a validated config's sequence shape");
  Check(GameIdentity(config->game()).rfind("invalid game", 0) != 0,
        "a validated config's game has no identity");
  CheckOk(NetOptionsFor(*config).status(), "a validated config's network options");
  PlayOneGame(*config, input);
}

}  // namespace
}  // namespace hanabi::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hanabi::fuzz::Run(data, size);
  return 0;
}
