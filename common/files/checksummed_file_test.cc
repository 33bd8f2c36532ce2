#include "common/files/checksummed_file.h"

#include <sys/stat.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "gtest/gtest.h"
#include "common/files/byte_io.h"

namespace hanabi {
namespace {

TEST(Crc32Test, IsZlibsCrc32AndContinuesAcrossPieces) {
  EXPECT_EQ(Crc32("123456789"), 0xCBF43926u);
  EXPECT_EQ(Crc32(""), 0u);
  EXPECT_EQ(Crc32("6789", Crc32("12345")), 0xCBF43926u);
  EXPECT_EQ(Crc32("", Crc32("123456789")), 0xCBF43926u);
  EXPECT_TRUE(ChecksumMatches(0xCBF43926u, Crc32("123456789")));
  EXPECT_FALSE(ChecksumMatches(0xCBF43927u, Crc32("123456789")));
}

class ChecksummedFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = ::testing::TempDir() + "/checksummed_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove(path_);
  }
  std::string ReadFile() const {
    std::ifstream in(path_, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  void WriteFile(const std::string& data) const {
    std::ofstream(path_, std::ios::binary | std::ios::trunc) << data;
  }
  // A body with pieces smaller and larger than the writer's 1 MiB buffer.
  static std::string Body() {
    std::string body;
    for (int i = 0; body.size() < (size_t{3} << 20); ++i)
      body += std::string(static_cast<size_t>(i * 7919 % 1500000), static_cast<char>('a' + i % 26));
    return body;
  }
  void WriteInPieces(const std::string& body) const {
    auto writer = ChecksummedFileWriter::Create(path_);
    ASSERT_TRUE(writer.ok()) << writer.status();
    for (size_t at = 0, i = 0; at < body.size(); ++i) {
      const size_t n = std::min(body.size() - at, i * 7919 % 1500000);
      ASSERT_TRUE((*writer)->Append(absl::string_view(body).substr(at, n)).ok());
      at += n;
    }
    ASSERT_TRUE((*writer)->Commit().ok());
  }
  std::string path_;
};

TEST_F(ChecksummedFileTest, WritesTheBodyThenItsCrc) {
  const std::string body = Body();
  WriteInPieces(body);
  std::string expected = body;
  PutValue<uint32_t>(&expected, Crc32(body));
  EXPECT_EQ(ReadFile(), expected);
  EXPECT_FALSE(std::filesystem::exists(path_ + ".tmp"));
}

TEST_F(ChecksummedFileTest, ReadsBackWhatWasWrittenInAnyPieces) {
  const std::string body = Body();
  WriteInPieces(body);
  auto reader = ChecksummedFileReader::Open(path_);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->remaining(), body.size());
  std::string read, piece;
  for (size_t n = 1; (*reader)->remaining() > 0; n = n * 3 + 1) {
    ASSERT_TRUE((*reader)->Take(std::min<uint64_t>(n, (*reader)->remaining()), &piece));
    read += piece;
  }
  EXPECT_EQ(read, body);
  EXPECT_FALSE((*reader)->Take(1, &piece));
  EXPECT_TRUE((*reader)->Intact());
  EXPECT_TRUE((*reader)->Intact());
}

TEST_F(ChecksummedFileTest, IntactReadsTheRestAndChecksIt) {
  WriteInPieces(Body());
  auto reader = ChecksummedFileReader::Open(path_);
  ASSERT_TRUE(reader.ok());
  uint64_t first;
  ASSERT_TRUE((*reader)->TakeValue(&first));
  EXPECT_TRUE((*reader)->Intact());
  EXPECT_EQ((*reader)->remaining(), 0u);
}

TEST_F(ChecksummedFileTest, ADamagedOrTruncatedFileIsNotIntact) {
  WriteInPieces(Body());
  const std::string good = ReadFile();
  std::string flipped = good;
  flipped[good.size() / 2] ^= 1;
  for (const std::string& bad :
       {flipped, good.substr(0, good.size() - 1), good.substr(0, 3), std::string()}) {
    WriteFile(bad);
    auto reader = ChecksummedFileReader::Open(path_);
    ASSERT_TRUE(reader.ok());
    EXPECT_FALSE((*reader)->Intact()) << bad.size() << " bytes";
  }
}

TEST_F(ChecksummedFileTest, AWriterNotCommittedLeavesTheOldFile) {
  WriteFile("old");
  {
    auto writer = ChecksummedFileWriter::Create(path_);
    ASSERT_TRUE(writer.ok());
    ASSERT_TRUE((*writer)->Append(Body()).ok());
    EXPECT_TRUE(std::filesystem::exists(path_ + ".tmp"));
  }
  EXPECT_FALSE(std::filesystem::exists(path_ + ".tmp"));
  EXPECT_EQ(ReadFile(), "old");
}

TEST_F(ChecksummedFileTest, AMissingFileIsNotFound) {
  EXPECT_EQ(ChecksummedFileReader::Open(path_ + ".nope").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(ChecksummedFileWriter::Create(path_ + ".no/such/dir").status().code(),
            absl::StatusCode::kInternal);
}

}  // namespace
}  // namespace hanabi
