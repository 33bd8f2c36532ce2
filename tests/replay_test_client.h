// Test fixture: inserting episodes into a replay server over one InsertEpisodes stream.
#ifndef HANABI_SAD_TESTS_REPLAY_TEST_CLIENT_H_
#define HANABI_SAD_TESTS_REPLAY_TEST_CLIENT_H_

#include <vector>

#include "absl/status/status.h"
#include "proto/replay_service.grpc.pb.h"

namespace hanabi::test_support {

// Sends `episodes` in one request and checks that every one was stored (its results go to
// `results` when given). INTERNAL naming the first episode's error, or the stream's status,
// otherwise.
absl::Status InsertAll(hanabi_sad::ReplayService::Stub& stub,
                       const std::vector<hanabi_sad::Episode>& episodes,
                       std::vector<hanabi_sad::InsertResult>* results = nullptr);

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_REPLAY_TEST_CLIENT_H_
