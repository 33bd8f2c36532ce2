#include "tests/replay_test_client.h"

#include "absl/strings/str_cat.h"

namespace hanabi::test_support {

absl::Status InsertAll(hanabi_sad::ReplayService::Stub& stub,
                       const std::vector<hanabi_sad::Episode>& episodes,
                       std::vector<hanabi_sad::InsertResult>* results) {
  grpc::ClientContext context;
  auto stream = stub.InsertEpisodes(&context);
  hanabi_sad::InsertEpisodesRequest request;
  for (const auto& e : episodes) *request.add_episodes() = e;
  hanabi_sad::InsertEpisodesResponse response;
  if (!stream->Write(request) || !stream->Read(&response)) {
    return absl::InternalError(
        absl::StrCat("insert stream broke: ", stream->Finish().error_message()));
  }
  if (results != nullptr) results->assign(response.results().begin(), response.results().end());
  for (const auto& r : response.results()) {
    if (r.error_code() != 0) {
      return absl::InternalError(absl::StrCat("episode ", r.sequence(), " rejected: ", r.error()));
    }
  }
  stream->WritesDone();
  const grpc::Status status = stream->Finish();
  if (!status.ok()) return absl::InternalError(status.error_message());
  return absl::OkStatus();
}

}  // namespace hanabi::test_support
