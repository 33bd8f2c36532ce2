#include "learner/tfrecord.h"

#include <cstdint>
#include <string>

#include "gtest/gtest.h"

namespace hanabi::learner {
namespace {

uint32_t LittleEndian32(const std::string& bytes, size_t at) {
  uint32_t value = 0;
  for (int i = 3; i >= 0; --i) value = (value << 8) | static_cast<uint8_t>(bytes[at + i]);
  return value;
}

TEST(Crc32cTest, MatchesKnownVectors) {
  EXPECT_EQ(Crc32c("123456789"), 0xe3069283u);
  EXPECT_EQ(Crc32c(""), 0u);
  // RFC 3720 (iSCSI) B.4.
  EXPECT_EQ(Crc32c(std::string(32, '\0')), 0x8a9136aau);
  EXPECT_EQ(Crc32c(std::string(32, '\xff')), 0x62a8ab43u);
  std::string ascending;
  for (int i = 0; i < 32; ++i) ascending.push_back(static_cast<char>(i));
  EXPECT_EQ(Crc32c(ascending), 0x46dd794eu);
}

TEST(Crc32cTest, MasksAsTfRecordDoes) {
  const uint32_t crc = 0xe3069283u;
  EXPECT_EQ(MaskedCrc32c("123456789"),
            static_cast<uint32_t>(((crc >> 15) | (crc << 17)) + 0xa282ead8u));
}

TEST(TfRecordTest, FramesDataWithLengthAndCrcs) {
  const std::string data = "hello, tensorboard";
  const std::string record = TfRecord(data);
  ASSERT_EQ(record.size(), data.size() + 16);
  EXPECT_EQ(LittleEndian32(record, 0), data.size());
  EXPECT_EQ(LittleEndian32(record, 4), 0u);  // the high half of the uint64 length
  EXPECT_EQ(LittleEndian32(record, 8), MaskedCrc32c(record.substr(0, 8)));
  EXPECT_EQ(record.substr(12, data.size()), data);
  EXPECT_EQ(LittleEndian32(record, 12 + data.size()), MaskedCrc32c(data));
}

}  // namespace
}  // namespace hanabi::learner
