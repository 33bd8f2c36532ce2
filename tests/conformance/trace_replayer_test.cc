#include "tests/conformance/trace_replayer.h"

#include <zlib.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace hanabi {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using Json = nlohmann::json;

const std::string kTraces = HANABI_TRACES_DIR;

std::vector<Json> ReadTrace(const std::string& name) {
  gzFile f = gzopen((kTraces + "/" + name).c_str(), "rb");
  EXPECT_NE(f, nullptr) << kTraces << "/" << name;
  std::string data;
  char buf[1 << 16];
  int n;
  while ((n = gzread(f, buf, sizeof(buf))) > 0) data.append(buf, n);
  gzclose(f);
  std::vector<Json> lines;
  for (absl::string_view line : absl::StrSplit(data, '\n', absl::SkipWhitespace())) {
    lines.push_back(Json::parse(line));
  }
  return lines;
}

// Writes `lines` (first game only) to a temporary plain .jsonl file.
std::string WriteFirstGame(const std::vector<Json>& lines, const std::string& name) {
  const std::string path = ::testing::TempDir() + "/" + name + ".jsonl";
  std::ofstream out(path);
  for (const Json& line : lines) {
    out << line.dump() << "\n";
    if (line.at("type") == "end") break;
  }
  return path;
}

class TraceReplayerTest : public ::testing::Test {
 protected:
  // A copy of the first game of `trace` with `edit` applied to its `index`-th line.
  std::string Corrupt(const std::string& trace, int index, const std::function<void(Json&)>& edit) {
    std::vector<Json> lines = ReadTrace(trace);
    edit(lines.at(index));
    return WriteFirstGame(lines, trace + "_corrupt");
  }
};

TEST_F(TraceReplayerTest, ReplaysARecordedTrace) {
  auto summary = ReplayTraceFile(kTraces + "/canonical_small_p2_policy2.jsonl.gz");
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_GT(summary->games, 0);
  EXPECT_GT(summary->steps, 0);
  // Each step compares every player's observation, in both modes, plus the final ones.
  EXPECT_EQ(summary->observations, 2L * 2 * (summary->steps + summary->games));
}

TEST_F(TraceReplayerTest, ChecksAColourShuffledTraceInEveryPlayersColours) {
  auto summary = ReplayTraceFile(kTraces + "/sad_op_full_p2_policy2.jsonl.gz");
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_TRUE(summary->colour_shuffled);
  EXPECT_GT(summary->steps, 0);
  // Every observation, in its observer's colours, and every move in the actor's.
  EXPECT_EQ(summary->observations, 2L * 2 * (summary->steps + summary->games));
  EXPECT_EQ(summary->mapped_moves, 2L * summary->steps);  // every step, in both modes
  // The moves in the acting player's colours are checked: line 3 is game 0's step 1, by
  // player 1, whose colours are shuffled; its legal moves left in real colours are a mismatch.
  const std::string unmapped = Corrupt("sad_op_full_p2_policy2.jsonl.gz", 3, [](Json& step) {
    ASSERT_EQ(step["player"], 1);
    ASSERT_NE(step["legal"], step["legal_perm"]);
    step["legal_perm"] = step["legal"];
  });
  auto mismatch = ReplayTraceFile(unmapped);
  EXPECT_EQ(mismatch.status().code(), absl::StatusCode::kFailedPrecondition) << mismatch.status();
  EXPECT_THAT(mismatch.status().message(), HasSubstr("legal moves in the player's colours"));
  // So is every observation in its observer's colours: element 0 (the own hand's zero slot)
  // set in player 1's view of step 1.
  const std::string seen = Corrupt("sad_op_full_p2_policy2.jsonl.gz", 3, [](Json& step) {
    std::string obs = step["obs"][1];
    step["obs"][1] = obs.insert(obs.find('|') + 1, "0,");
  });
  auto wrong_view = ReplayTraceFile(seen);
  EXPECT_EQ(wrong_view.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(wrong_view.status().message(), HasSubstr("observation of observer 1: element 0"));
  // The real-colour game is still checked: a wrong dealt card is a mismatch.
  const std::string path = Corrupt("sad_op_full_p2_policy2.jsonl.gz", 2, [](Json& step) {
    step["dealt"] = step["dealt"].get<int>() == 0 ? 1 : 0;
  });
  auto result = ReplayTraceFile(path);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kFailedPrecondition) << result.status();
  EXPECT_THAT(result.status().message(), HasSubstr("dealt card"));
}

TEST_F(TraceReplayerTest, NamesTheElementAndSectionOfACanonicalMismatch) {
  // Line 2 is game 0's step 0: flip the first bit of observer 1's observation (a card of
  // player 0's hand, as observer 1 sees it).
  const std::string path = Corrupt("canonical_full_p2_policy0.jsonl.gz", 2, [](Json& step) {
    std::string obs = step["obs"][1];
    obs[0] = obs[0] == '0' ? '8' : '0';
    step["obs"][1] = obs;
  });
  auto result = ReplayTraceFile(path);
  ASSERT_EQ(result.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(result.status().message(),
              AllOf(HasSubstr(path), HasSubstr("game 0 step 0"), HasSubstr("observer 1"),
                    HasSubstr("element 0 (section hands)")));
}

TEST_F(TraceReplayerTest, NamesTheSectionOfASadMismatch) {
  const std::string path = Corrupt("sad_full_p2_policy0.jsonl.gz", 2, [](Json& step) {
    std::string obs = step["obs"][0];
    const size_t at = obs.find("433:0.06");
    ASSERT_NE(at, std::string::npos);
    obs.replace(at, 8, "433:0.07");
    step["obs"][0] = obs;
  });
  auto result = ReplayTraceFile(path);
  EXPECT_THAT(result.status().message(),
              AllOf(HasSubstr("observer 0"), HasSubstr("element 433 (section card_knowledge)")));
}

TEST_F(TraceReplayerTest, DetectsWrongDealsLegalMovesAndCounters) {
  auto deal = ReplayTraceFile(Corrupt("canonical_full_p2_policy0.jsonl.gz", 2, [](Json& step) {
    step["dealt"] = (step["dealt"].get<int>() + 1) % 25;
  }));
  EXPECT_THAT(deal.status().message(), AllOf(HasSubstr("step 0"), HasSubstr("dealt card")));

  auto legal = ReplayTraceFile(
      Corrupt("canonical_full_p2_policy0.jsonl.gz", 2, [](Json& step) { step["legal"].erase(0); }));
  EXPECT_THAT(legal.status().message(), HasSubstr("legal moves"));

  auto info = ReplayTraceFile(Corrupt("canonical_full_p2_policy0.jsonl.gz", 2, [](Json& step) {
    step["info"] = step["info"].get<int>() - 1;
  }));
  EXPECT_THAT(info.status().message(), HasSubstr(": info: expected"));

  // The end line of game 0: a wrong recorded deal list fails the recorded-deals replay.
  std::vector<Json> lines = ReadTrace("canonical_full_p2_policy0.jsonl.gz");
  size_t end = 0;
  while (lines[end]["type"] != "end") ++end;
  auto deals = ReplayTraceFile(Corrupt("canonical_full_p2_policy0.jsonl.gz", static_cast<int>(end),
                                       [](Json& e) { std::swap(e["deals"][0], e["deals"][5]); }));
  EXPECT_THAT(deals.status().message(), HasSubstr("deals"));
}

TEST_F(TraceReplayerTest, MalformedAndMissingFilesAreClearErrors) {
  const std::string bad = ::testing::TempDir() + "/malformed.jsonl";
  std::ofstream(bad) << "{\"type\": \"config\", \"params\": \n";
  auto malformed = ReplayTraceFile(bad);
  EXPECT_EQ(malformed.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(malformed.status().message(), HasSubstr("malformed trace"));

  // A game cut short (no end line) is named, not silently skipped.
  std::vector<Json> lines = ReadTrace("canonical_full_p2_policy0.jsonl.gz");
  lines.resize(4);
  const std::string truncated = WriteFirstGame(lines, "truncated");
  EXPECT_THAT(ReplayTraceFile(truncated).status().message(), HasSubstr("game 0 has no end line"));

  EXPECT_EQ(ReplayTraceFile(kTraces + "/no_such_trace.jsonl.gz").status().code(),
            absl::StatusCode::kNotFound);
  const std::string empty_dir = ::testing::TempDir() + "/no_traces_here";
  std::filesystem::create_directories(empty_dir);
  EXPECT_EQ(ListTraceFiles(empty_dir).status().code(), absl::StatusCode::kNotFound);
  auto all = ListTraceFiles(kTraces);
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_GE(all->size(), 45u);
}

}  // namespace
}  // namespace hanabi
