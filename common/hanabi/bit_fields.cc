#include "common/hanabi/bit_fields.h"

namespace hanabi {
namespace bits {

ByteTables::ByteTables() {
  for (int b = 0; b < 256; ++b) {
    for (int i = 0; i < 8; ++i) {
      floats[b][i] = (b >> i) & 1 ? 1.0f : 0.0f;
      masks[b][i] = (b >> i) & 1 ? 0xffffffffu : 0u;
    }
  }
}

const ByteTables kTables;

void ExpandBits(const uint64_t* w, int offset, int n, float* out) {
  int i = 0;
  if ((offset & 7) == 0) {
    // Byte-aligned: walk whole words.
    while (i + 64 <= n) {
      uint64_t v = w[(offset + i) >> 6] >> ((offset + i) & 63);
      const int take = 64 - ((offset + i) & 63);
      for (int k = 0; k < take; k += 8, v >>= 8) {
        std::memcpy(out + i + k, kTables.floats[v & 0xff], 8 * sizeof(float));
      }
      i += take;
    }
  }
  for (; i + 32 <= n; i += 32) ExpandWord(ReadBits(w, offset + i, 32), 32, out + i);
  if (i < n) ExpandWord(ReadBits(w, offset + i, n - i), n - i, out + i);
}

}  // namespace bits
}  // namespace hanabi
