#include "common/hanabi/bit_fields.h"

#include <random>
#include <vector>

#include "gtest/gtest.h"

namespace hanabi::bits {
namespace {

// Every form this CPU runs (the wide-store ones and the table) writes each bit as 0.0f or
// 1.0f, at every offset and length, and nothing past the end.
TEST(BitFieldsTest, EveryExpandFormWritesTheBitsAtEveryOffsetAndLength) {
  std::mt19937_64 rng(1);
  std::vector<uint64_t> words(20);
  for (uint64_t& w : words) w = rng();
  for (const ExpandForm& form : ExpandBitsForms()) {
    for (int offset = 0; offset < 70; ++offset) {
      for (int n = 0; n <= 1000; n += (n < 80 ? 1 : 37)) {
        std::vector<float> got(n + 8, -1.0f);
        form.expand(words.data(), offset, n, got.data());
        for (int i = 0; i < n; ++i) {
          const bool bit = (words[(offset + i) / 64] >> ((offset + i) % 64)) & 1;
          ASSERT_EQ(got[i], bit ? 1.0f : 0.0f)
              << form.name << ": offset " << offset << ", " << n << " bits, bit " << i;
        }
        for (int i = n; i < n + 8; ++i) {
          ASSERT_EQ(got[i], -1.0f) << form.name << " wrote past the end";
        }
      }
    }
  }
  std::vector<float> out(64);
  ExpandBits(words.data(), 3, 64, out.data());  // the form in use: the first
  std::vector<float> first(64);
  ExpandBitsForms().front().expand(words.data(), 3, 64, first.data());
  EXPECT_EQ(out, first);
}

}  // namespace
}  // namespace hanabi::bits
