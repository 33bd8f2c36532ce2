// Bit-field helpers over arrays of 64-bit words, and the expansion of bits into 0.0 / 1.0
// floats, shared by the observation encoders and the learner's batch unpacking (legal masks).
#ifndef HANABI_SAD_COMMON_HANABI_BIT_FIELDS_H_
#define HANABI_SAD_COMMON_HANABI_BIT_FIELDS_H_

#include <cstdint>
#include <cstring>
#include <vector>

namespace hanabi {
namespace bits {

inline void SetBit(uint64_t* w, int i) { w[i >> 6] |= uint64_t{1} << (i & 63); }

// Ors `value`, `width` <= 32 bits wide, into the bits starting at `offset`.
inline void OrBits(uint64_t* w, int offset, uint64_t value, int width) {
  const int word = offset >> 6;
  const int shift = offset & 63;
  w[word] |= value << shift;
  if (shift + width > 64) w[word + 1] |= value >> (64 - shift);
}

// Reads `width` <= 32 bits starting at bit `offset`. The second word is read only when the
// field reaches into it, so a field never reads past the array.
inline uint32_t ReadBits(const uint64_t* w, int offset, int width) {
  const int word = offset >> 6;
  const int shift = offset & 63;
  uint64_t v = w[word] >> shift;
  if (shift + width > 64) v |= w[word + 1] << (64 - shift);
  return static_cast<uint32_t>(v & ((uint64_t{1} << width) - 1));
}

// Portable popcount: the default build targets baseline x86-64, where __builtin_popcount is a
// library call.
inline int PopCount32(uint32_t x) {
  x = x - ((x >> 1) & 0x55555555u);
  x = (x & 0x33333333u) + ((x >> 2) & 0x33333333u);
  x = (x + (x >> 4)) & 0x0f0f0f0fu;
  return static_cast<int>((x * 0x01010101u) >> 24);
}

// kByteFloats[b][i] is bit i of b as 0.0f / 1.0f; kByteMasks[b][i] as 0 / 0xffffffff.
struct ByteTables {
  float floats[256][8];
  uint32_t masks[256][8];
  ByteTables();
};
extern const ByteTables kTables;

// Writes the low `width` <= 32 bits of `value` as floats.
inline void ExpandWord(uint32_t value, int width, float* out) {
  for (int k = 0; k < width; k += 8, value >>= 8) {
    const int n = width - k < 8 ? width - k : 8;
    std::memcpy(out + k, kTables.floats[value & 0xff], n * sizeof(float));
  }
}

// Writes `n` bits from bit `offset` as floats, with AVX2 stores where the CPU has them, else
// from a byte table; chosen once, on first use.
void ExpandBits(const uint64_t* w, int offset, int n, float* out);
// Every form of ExpandBits this CPU can run, by name ("avx2", "table"), the one
// ExpandBits uses first: for tests that compare them.
struct ExpandForm {
  const char* name;
  void (*expand)(const uint64_t* w, int offset, int n, float* out);
};
std::vector<ExpandForm> ExpandBitsForms();

}  // namespace bits
}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_BIT_FIELDS_H_
