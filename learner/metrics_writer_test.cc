#include "learner/metrics_writer.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gtest/gtest.h"
#include "learner/tfrecord.h"
#include "nlohmann/json.hpp"
#include "proto/tensorboard_event.pb.h"

namespace hanabi::learner {
namespace {

namespace fs = std::filesystem;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

uint64_t LittleEndian(const std::string& bytes, size_t at, int width) {
  uint64_t value = 0;
  for (int i = width - 1; i >= 0; --i) value = (value << 8) | static_cast<uint8_t>(bytes[at + i]);
  return value;
}

// The Events of a TFRecord file, failing the test on a bad CRC, a short record or an Event that
// does not parse.
std::vector<tensorboard::Event> ReadEvents(const std::string& path) {
  const std::string bytes = ReadFile(path);
  std::vector<tensorboard::Event> events;
  size_t at = 0;
  while (at < bytes.size()) {
    if (bytes.size() - at < 12) {
      ADD_FAILURE() << "short record header at " << at;
      break;
    }
    const uint64_t length = LittleEndian(bytes, at, 8);
    EXPECT_EQ(LittleEndian(bytes, at + 8, 4), MaskedCrc32c(bytes.substr(at, 8))) << "at " << at;
    if (bytes.size() - at - 12 < length + 4) {
      ADD_FAILURE() << "short record at " << at;
      break;
    }
    const std::string data = bytes.substr(at + 12, length);
    EXPECT_EQ(LittleEndian(bytes, at + 12 + length, 4), MaskedCrc32c(data)) << "at " << at;
    tensorboard::Event event;
    EXPECT_TRUE(event.ParseFromString(data)) << "at " << at;
    events.push_back(event);
    at += 12 + length + 4;
  }
  return events;
}

std::vector<nlohmann::json> ReadJsonLines(const std::string& path) {
  std::vector<nlohmann::json> lines;
  const std::string text = ReadFile(path);
  EXPECT_TRUE(text.empty() || text.back() == '\n');
  for (const absl::string_view line : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    lines.push_back(nlohmann::json::parse(line));  // throws, failing the test, on bad JSON
  }
  return lines;
}

std::vector<std::string> EventFiles(const std::string& dir) {
  std::vector<std::string> files;
  for (const fs::directory_entry& entry : fs::directory_iterator(dir)) {
    if (entry.path().filename().string().rfind("events.out.tfevents.", 0) == 0) {
      files.push_back(entry.path().string());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

void ExpectFileVersion(const tensorboard::Event& event) {
  EXPECT_EQ(event.what_case(), tensorboard::Event::kFileVersion);
  EXPECT_EQ(event.file_version(), "brain.Event:2");
  EXPECT_NEAR(event.wall_time(), absl::ToUnixSeconds(absl::Now()), 60);
}

class MetricsWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = (fs::path(::testing::TempDir()) /
            absl::StrCat("metrics_writer_test_", getpid(), "_",
                         ::testing::UnitTest::GetInstance()->current_test_info()->name()) /
            "run")
               .string();
    fs::remove_all(fs::path(dir_).parent_path());
  }
  void TearDown() override { fs::remove_all(fs::path(dir_).parent_path()); }

  std::string dir_;
};

TEST_F(MetricsWriterTest, WritesJsonLinesAndATensorBoardEventFile) {
  auto writer = MetricsWriter::Create(dir_);
  ASSERT_TRUE(writer.ok()) << writer.status();
  ASSERT_TRUE((*writer)->Write(10, {{"loss", 0.5}, {"eval/score", 12.25}}).ok());
  ASSERT_TRUE((*writer)->Write(20, {{"loss", 0.25}, {"zero", 0.0}}).ok());

  // Flushed: readable while the writer is still open.
  EXPECT_EQ((*writer)->jsonl_path(), dir_ + "/metrics.jsonl");
  const std::vector<nlohmann::json> lines = ReadJsonLines((*writer)->jsonl_path());
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_TRUE(absl::StartsWith(ReadFile((*writer)->jsonl_path()), "{\"time\":"));
  EXPECT_NEAR(lines[0]["time"].get<double>(), absl::ToUnixSeconds(absl::Now()), 60);
  EXPECT_EQ(lines[0]["step"], 10);
  EXPECT_EQ(lines[0]["loss"], 0.5);
  EXPECT_EQ(lines[0]["eval/score"], 12.25);
  EXPECT_EQ(lines[1]["step"], 20);
  EXPECT_EQ(lines[1]["zero"], 0.0);
  EXPECT_EQ(lines[1].size(), 4u);

  const std::vector<std::string> files = EventFiles(dir_);
  ASSERT_EQ(files.size(), 1u);
  EXPECT_EQ(files[0], (*writer)->event_path());
  char host[256] = {};
  ASSERT_EQ(gethostname(host, sizeof(host) - 1), 0);
  const std::string name = fs::path(files[0]).filename().string();
  const std::string prefix = "events.out.tfevents.";
  const std::string suffix = absl::StrCat(".", host);
  ASSERT_TRUE(absl::StartsWith(name, prefix) && absl::EndsWith(name, suffix)) << name;
  int64_t seconds = 0;
  ASSERT_TRUE(absl::SimpleAtoi(
      name.substr(prefix.size(), name.size() - prefix.size() - suffix.size()), &seconds))
      << name;
  EXPECT_NEAR(seconds, absl::ToUnixSeconds(absl::Now()), 60);
  const std::vector<tensorboard::Event> events = ReadEvents(files[0]);
  ASSERT_EQ(events.size(), 3u);
  ExpectFileVersion(events[0]);
  EXPECT_EQ(events[1].step(), 10);
  EXPECT_DOUBLE_EQ(events[1].wall_time(), lines[0]["time"].get<double>());
  ASSERT_EQ(events[1].summary().value_size(), 2);
  EXPECT_EQ(events[1].summary().value(0).tag(), "loss");
  EXPECT_EQ(events[1].summary().value(0).simple_value(), 0.5f);
  EXPECT_EQ(events[1].summary().value(1).tag(), "eval/score");
  EXPECT_EQ(events[1].summary().value(1).simple_value(), 12.25f);
  EXPECT_EQ(events[2].step(), 20);
  ASSERT_EQ(events[2].summary().value_size(), 2);
  EXPECT_EQ(events[2].summary().value(1).tag(), "zero");
  // A zero is written, not left out as proto3 would leave a plain float field.
  EXPECT_EQ(events[2].summary().value(1).value_case(), tensorboard::Summary::Value::kSimpleValue);
}

TEST_F(MetricsWriterTest, ReopeningAppendsToTheJsonLinesAndStartsANewEventFile) {
  for (int64_t step : {1, 2}) {
    auto writer = MetricsWriter::Create(dir_);
    ASSERT_TRUE(writer.ok()) << writer.status();
    ASSERT_TRUE((*writer)->Write(step, {{"loss", 1.0 / step}}).ok());
  }
  const std::vector<nlohmann::json> lines = ReadJsonLines(dir_ + "/metrics.jsonl");
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0]["step"], 1);
  EXPECT_EQ(lines[1]["step"], 2);
  const std::vector<std::string> files = EventFiles(dir_);
  ASSERT_EQ(files.size(), 2u);  // the same second gets a ".1"
  for (int i = 0; i < 2; ++i) {
    const std::vector<tensorboard::Event> events = ReadEvents(files[i]);
    ASSERT_EQ(events.size(), 2u) << files[i];
    ExpectFileVersion(events[0]);
    EXPECT_EQ(events[1].step(), i + 1) << files[i];
  }
}

TEST_F(MetricsWriterTest, HistoryHoldsEveryRecordOfTheRunDirFromAnIndexOn) {
  {
    auto first = MetricsWriter::Create(dir_);
    ASSERT_TRUE(first.ok()) << first.status();
    ASSERT_TRUE((*first)->Write(1, {{"loss", 1.0}}).ok());
    ASSERT_TRUE((*first)->Write(2, {{"eval/mean_score", 3.5}}).ok());
  }
  auto writer = MetricsWriter::Create(dir_);  // a resumed run
  ASSERT_TRUE(writer.ok()) << writer.status();
  ASSERT_TRUE((*writer)->Write(3, {{"loss", 0.5}}).ok());

  const nlohmann::json all = nlohmann::json::parse((*writer)->HistoryJson(0));
  EXPECT_EQ(all["from"], 0);
  EXPECT_EQ(all["next"], 3);
  ASSERT_EQ(all["records"].size(), 3u);
  const std::vector<nlohmann::json> lines = ReadJsonLines((*writer)->jsonl_path());
  for (int i = 0; i < 3; ++i) EXPECT_EQ(all["records"][i], lines[i]) << i;
  EXPECT_EQ(all["records"][1]["eval/mean_score"], 3.5);

  const nlohmann::json rest = nlohmann::json::parse((*writer)->HistoryJson(2));
  EXPECT_EQ(rest["next"], 3);
  ASSERT_EQ(rest["records"].size(), 1u);
  EXPECT_EQ(rest["records"][0]["step"], 3);
  const nlohmann::json none = nlohmann::json::parse((*writer)->HistoryJson(7));
  EXPECT_EQ(none["next"], 3);
  EXPECT_TRUE(none["records"].empty());
}

TEST_F(MetricsWriterTest, SkipsLinesThatAreNotRecordsAndEndsATornLine) {
  fs::create_directories(dir_);
  // A good record, junk, an object without a step, and a record torn by a crash mid-write.
  std::ofstream(dir_ + "/metrics.jsonl") << "{\"time\": 1, \"step\": 5, \"loss\": 2}\n"
                                         << "not json\n{\"time\": 2}\n{\"time\": 3, \"st";
  auto writer = MetricsWriter::Create(dir_);
  ASSERT_TRUE(writer.ok()) << writer.status();
  ASSERT_TRUE((*writer)->Write(6, {{"loss", 1.0}}).ok());
  const nlohmann::json history = nlohmann::json::parse((*writer)->HistoryJson(0));
  ASSERT_EQ(history["records"].size(), 2u);
  EXPECT_EQ(history["records"][0]["step"], 5);
  EXPECT_EQ(history["records"][1]["step"], 6);
  // The new record starts its own line: the file's last line parses.
  const std::string text = ReadFile((*writer)->jsonl_path());
  const std::vector<absl::string_view> file_lines = absl::StrSplit(text, '\n', absl::SkipEmpty());
  ASSERT_EQ(file_lines.size(), 5u);
  EXPECT_EQ(nlohmann::json::parse(file_lines.back())["step"], 6);
}

TEST_F(MetricsWriterTest, WritesNaNAsNullInJson) {
  auto writer = MetricsWriter::Create(dir_);
  ASSERT_TRUE(writer.ok()) << writer.status();
  ASSERT_TRUE((*writer)->Write(3, {{"loss", std::nan("")}}).ok());
  const std::vector<nlohmann::json> lines = ReadJsonLines((*writer)->jsonl_path());
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_TRUE(lines[0]["loss"].is_null());
  const std::vector<tensorboard::Event> events = ReadEvents((*writer)->event_path());
  ASSERT_EQ(events.size(), 2u);
  EXPECT_TRUE(std::isnan(events[1].summary().value(0).simple_value()));
}

TEST_F(MetricsWriterTest, RefusesBadNamesWritingNothing) {
  auto writer = MetricsWriter::Create(dir_);
  ASSERT_TRUE(writer.ok()) << writer.status();
  const std::vector<std::vector<std::pair<std::string, double>>> bad = {
      {{"", 1.0}}, {{"time", 1.0}}, {{"step", 1.0}}, {{"a", 1.0}, {"a", 2.0}}, {{"\xff", 1.0}}};
  for (const auto& scalars : bad) {
    const absl::Status status = (*writer)->Write(1, scalars);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << scalars[0].first << status;
  }
  EXPECT_TRUE(ReadFile((*writer)->jsonl_path()).empty());
  EXPECT_EQ(ReadEvents((*writer)->event_path()).size(), 1u);
}

TEST_F(MetricsWriterTest, RefusesARunDirItCannotCreate) {
  EXPECT_EQ(MetricsWriter::Create("").status().code(), absl::StatusCode::kInvalidArgument);
  fs::create_directories(fs::path(dir_).parent_path());
  std::ofstream(dir_) << "a file, not a directory";
  const auto writer = MetricsWriter::Create(dir_ + "/sub");
  ASSERT_FALSE(writer.ok());
  EXPECT_EQ(writer.status().code(), absl::StatusCode::kInternal) << writer.status();
  EXPECT_NE(writer.status().message().find(dir_ + "/sub"), absl::string_view::npos);
}

}  // namespace
}  // namespace hanabi::learner
