// TFRecord framing, the container of TensorBoard event files: each record is
//   uint64 length (little endian) | uint32 masked CRC-32C of those 8 bytes |
//   data | uint32 masked CRC-32C of data
// where the masked CRC of a CRC c is ((c >> 15) | (c << 17)) + 0xa282ead8. Pure functions.
#ifndef HANABI_SAD_LEARNER_TFRECORD_H_
#define HANABI_SAD_LEARNER_TFRECORD_H_

#include <cstdint>
#include <string>

#include "absl/strings/string_view.h"

namespace hanabi::learner {

// CRC-32C (Castagnoli, reflected polynomial 0x82f63b78): Crc32c("123456789") == 0xe3069283.
// Debian 12's Abseil (20220623) predates absl/crc, hence our own.
uint32_t Crc32c(absl::string_view data);

// The CRC TFRecord stores for `data`.
uint32_t MaskedCrc32c(absl::string_view data);

// `data` framed as one record, ready to append to a file.
std::string TfRecord(absl::string_view data);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_TFRECORD_H_
