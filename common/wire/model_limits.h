// Limits shared by the run config's validation (no LibTorch) and the network.
#ifndef HANABI_SAD_COMMON_WIRE_MODEL_LIMITS_H_
#define HANABI_SAD_COMMON_WIRE_MODEL_LIMITS_H_

namespace hanabi {

// Largest observation (in binary values) a tabular model indexes: its table has 2^n rows.
inline constexpr int kMaxTabularObservation = 16;

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_WIRE_MODEL_LIMITS_H_
