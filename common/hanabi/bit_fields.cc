#include "common/hanabi/bit_fields.h"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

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

namespace {

// The portable form: each byte's eight floats copied from a table.
void ExpandBitsTable(const uint64_t* w, int offset, int n, float* out) {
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

#if defined(__x86_64__)
// Wide stores where the CPU has them (the default build targets baseline x86-64, so this is
// compiled for AVX2 and chosen at run time): 8 bits into 8 floats with one compare and one
// store. Same floats as the table, faster (training_batch_benchmark). Not AVX-512: its masked
// moves were no faster here, measured on resident memory.
__attribute__((target("avx2"))) void ExpandBitsAvx2(const uint64_t* w, int offset, int n,
                                                    float* out) {
  const __m256i lanes = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
  const __m256 ones = _mm256_set1_ps(1.0f);
  int i = 0;
  for (; i + 32 <= n; i += 32) {
    uint32_t v = ReadBits(w, offset + i, 32);
    for (int k = 0; k < 32; k += 8, v >>= 8) {
      const __m256i set = _mm256_cmpeq_epi32(
          _mm256_and_si256(_mm256_set1_epi32(static_cast<int>(v & 0xff)), lanes), lanes);
      _mm256_storeu_ps(out + i + k, _mm256_and_ps(_mm256_castsi256_ps(set), ones));
    }
  }
  if (i < n) ExpandWord(ReadBits(w, offset + i, n - i), n - i, out + i);
}
#endif

}  // namespace

std::vector<ExpandForm> ExpandBitsForms() {
  std::vector<ExpandForm> forms;
#if defined(__x86_64__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2")) forms.push_back({"avx2", ExpandBitsAvx2});
#endif
  forms.push_back({"table", ExpandBitsTable});
  return forms;
}

void ExpandBits(const uint64_t* w, int offset, int n, float* out) {
  // Chosen on first use (a function-local static: safe from any other static initializer).
  static const auto expand = ExpandBitsForms().front().expand;
  expand(w, offset, n, out);
}

}  // namespace bits
}  // namespace hanabi
