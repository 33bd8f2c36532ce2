// Label slow: it reads 4 GiB (about 10 s here, most of it the kernel's zero pages).
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>

#include "gtest/gtest.h"
#include "common/files/byte_io.h"
#include "common/files/checksummed_file.h"

namespace hanabi {
namespace {

// A file past 4 GiB, of which only the last pages are written (sparse): the reader's sizes and
// the CRC are 64-bit, so the CRC at its end is found and checked.
TEST(ChecksummedFileLargeTest, AFileBeyondFourGibibytesIsReadToItsEnd) {
  const std::string path = ::testing::TempDir() + "/checksummed_large";
  const uint64_t body_size = (uint64_t{1} << 32) + 4096;
  {
    std::ofstream out(path, std::ios::binary);
    out.seekp(static_cast<std::streamoff>(body_size - 1));
    out.put('x');
  }
  ASSERT_EQ(std::filesystem::file_size(path), body_size);
  // The CRC of 4 GiB + 4095 zero bytes and an 'x', computed here rather than read back.
  const std::string zeros(size_t{1} << 26, '\0');
  uint32_t crc = 0;
  for (uint64_t done = 0; done < body_size - 1;) {
    const uint64_t n = std::min<uint64_t>(zeros.size(), body_size - 1 - done);
    crc = Crc32(absl::string_view(zeros).substr(0, n), crc);
    done += n;
  }
  crc = Crc32("x", crc);
  std::string tail;
  PutValue<uint32_t>(&tail, crc);
  std::ofstream(path, std::ios::binary | std::ios::app) << tail;

  auto reader = ChecksummedFileReader::Open(path);
  ASSERT_TRUE(reader.ok());
  EXPECT_EQ((*reader)->remaining(), body_size);
  EXPECT_TRUE((*reader)->Intact());
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace hanabi
