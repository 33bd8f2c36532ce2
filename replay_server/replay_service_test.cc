// ReplayService against a ReplayServer in this process, over an in-process channel.
#include <atomic>
#include <cmath>
#include <fstream>
#include <limits>
#include <memory>
#include <random>
#include <set>
#include <thread>
#include <vector>

#include "absl/synchronization/barrier.h"
#include "absl/synchronization/notification.h"
#include "absl/strings/str_cat.h"
#include "common/hanabi/hanabi_env.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/insert_stream_owner.h"
#include "gmock/gmock.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "gtest/gtest.h"
#include "replay_server/replay_server.h"
#include "tests/episode_fixtures.h"
#include "tests/poll_until.h"

namespace hanabi::replay {
namespace {

using hanabi_sad::InsertEpisodesRequest;
using hanabi_sad::InsertEpisodesResponse;
using test_support::PollUntil;
using ::testing::HasSubstr;

class ReplayServiceTest : public ::testing::Test {
 protected:
  void Start(const std::vector<std::string>& overrides) {
    // The in-process channel is one connection for every stream of a test: its quota is the
    // tests' own concern (InsertStreamsArePerConnectionAndIdleOnesEnd).
    std::vector<std::string> all = {"game.preset=Hanabi-Very-Small", "replay.capacity=128",
                                    "replay.min_size_to_sample=4",
                                    "replay.listen_address=127.0.0.1:0",
                                    "replay.max_insert_streams_per_connection=1000"};
    all.insert(all.end(), overrides.begin(), overrides.end());
    auto config = ResolveRunConfig("", all);
    ASSERT_TRUE(config.ok()) << config.status();
    config_ = *config;
    auto server = ReplayServer::Create(config_);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    channel_ = server_->InProcessChannel();
    stub_ = hanabi_sad::ReplayService::NewStub(channel_);
    env_ = *CreateEnvironment(config_.game(), 11);
  }
  void SetUp() override { Start({}); }

  hanabi_sad::Episode Make(const std::string& actor, uint64_t seq) {
    return test_support::RecordRandomEpisode(env_.get(), &rng_, actor, seq);
  }

  // Inserts over one stream, one request per call to `batches`, returning every result.
  std::vector<hanabi_sad::InsertResult> Insert(
      const std::vector<std::vector<hanabi_sad::Episode>>& batches) {
    grpc::ClientContext context;
    auto stream = stub_->InsertEpisodes(&context);
    std::vector<hanabi_sad::InsertResult> results;
    for (const auto& batch : batches) {
      InsertEpisodesRequest request;
      for (const auto& e : batch) *request.add_episodes() = e;
      EXPECT_TRUE(stream->Write(request));
      InsertEpisodesResponse response;
      EXPECT_TRUE(stream->Read(&response));
      EXPECT_EQ(response.results_size(), static_cast<int>(batch.size()));
      results.insert(results.end(), response.results().begin(), response.results().end());
    }
    stream->WritesDone();
    EXPECT_TRUE(stream->Finish().ok());
    return results;
  }

  hanabi_sad::ReplayStats Stats() {
    grpc::ClientContext context;
    hanabi_sad::GetStatsResponse response;
    EXPECT_TRUE(stub_->GetStats(&context, {}, &response).ok());
    return response.stats();
  }

  hanabi_sad::RunConfig config_;
  std::unique_ptr<ReplayServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<hanabi_sad::ReplayService::Stub> stub_;
  std::unique_ptr<Environment> env_;
  std::mt19937_64 rng_{5};
};

TEST_F(ReplayServiceTest, InsertAcknowledgesEveryEpisodeWithItsKey) {
  const auto results = Insert({{Make("a", 0), Make("a", 1)}, {Make("a", 2)}});
  ASSERT_EQ(results.size(), 3u);
  for (uint64_t i = 0; i < 3; ++i) {
    EXPECT_EQ(results[i].key(), i);
    EXPECT_EQ(results[i].sequence(), i);
    EXPECT_FALSE(results[i].duplicate());
    EXPECT_EQ(results[i].error_code(), 0);
  }
  EXPECT_EQ(Stats().size(), 3);
}

TEST_F(ReplayServiceTest, ResendAfterReconnectIsNotStoredTwice) {
  const hanabi_sad::Episode e0 = Make("a", 0), e1 = Make("a", 1);
  Insert({{e0, e1}});
  const auto again = Insert({{e1, Make("a", 2)}});  // a new stream, as after a reconnect
  EXPECT_TRUE(again[0].duplicate());
  EXPECT_EQ(again[0].key(), 1u);
  EXPECT_FALSE(again[1].duplicate());
  const auto stats = Stats();
  EXPECT_EQ(stats.size(), 3);
  EXPECT_EQ(stats.duplicates(), 1);
}

TEST_F(ReplayServiceTest, InvalidEpisodesAreRejectedAloneAndCounted) {
  hanabi_sad::Episode bad = Make("a", 1);
  bad.set_num_steps(500);
  hanabi_sad::Episode wrong_players = Make("a", 2);
  wrong_players.set_num_players(4);
  const auto results = Insert({{Make("a", 0), bad, wrong_players}});
  EXPECT_EQ(results[0].error_code(), 0);
  EXPECT_EQ(results[1].error_code(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_THAT(results[1].error(), HasSubstr("num_steps"));
  EXPECT_THAT(results[2].error(), HasSubstr("players"));
  const auto stats = Stats();
  EXPECT_EQ(stats.size(), 1);
  EXPECT_EQ(stats.rejected().at("num_steps"), 1);
  EXPECT_EQ(stats.rejected().at("num_players"), 1);
}

TEST_F(ReplayServiceTest, SamplingStreamsBatchesWithProbabilitiesAndSize) {
  std::vector<hanabi_sad::Episode> batch;
  for (uint64_t i = 0; i < 6; ++i) batch.push_back(Make("a", i));
  Insert({batch});
  grpc::ClientContext context;
  hanabi_sad::SampleEpisodesRequest request;
  request.set_batch_size(5);
  request.set_max_batches(3);
  auto reader = stub_->SampleEpisodes(&context, request);
  hanabi_sad::SampleEpisodesResponse response;
  int batches = 0;
  while (reader->Read(&response)) {
    ++batches;
    EXPECT_EQ(response.episodes_size(), 5);
    EXPECT_EQ(response.replay_size(), 6);
    for (const auto& s : response.episodes()) {
      EXPECT_LT(s.key(), 6u);
      EXPECT_GT(s.probability(), 0.0);
      EXPECT_EQ(s.episode().actor_id(), "a");
      EXPECT_EQ(s.episode().sequence(), s.key());
    }
  }
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_EQ(batches, 3);

  grpc::ClientContext bad_context;
  request.set_batch_size(0);
  auto bad = stub_->SampleEpisodes(&bad_context, request);
  while (bad->Read(&response)) {
  }
  EXPECT_EQ(bad->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(ReplayServiceTest, PriorityUpdatesIgnoreEvictedKeysAndRejectBadInput) {
  Insert({{Make("a", 0), Make("a", 1)}});
  grpc::ClientContext context;
  hanabi_sad::UpdatePrioritiesRequest request;
  for (uint64_t k : {0, 1, 99}) request.add_keys(k);
  for (double p : {2.0, 0.5, 1.0}) request.add_priorities(p);
  hanabi_sad::UpdatePrioritiesResponse response;
  ASSERT_TRUE(stub_->UpdatePriorities(&context, request, &response).ok());
  EXPECT_EQ(response.updated(), 2);
  EXPECT_EQ(response.ignored_evicted(), 1);

  grpc::ClientContext bad_context;
  request.add_keys(5);
  const grpc::Status bad = stub_->UpdatePriorities(&bad_context, request, &response);
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(bad.error_message(), HasSubstr("4 keys but 3 priorities"));
}

// Reads a sample stream to its end and returns its status.
grpc::Status SampleStatus(hanabi_sad::ReplayService::Stub& stub, int batch_size) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  hanabi_sad::SampleEpisodesRequest request;
  request.set_batch_size(batch_size);
  request.set_max_batches(1);
  auto reader = stub.SampleEpisodes(&context, request);
  hanabi_sad::SampleEpisodesResponse response;
  while (reader->Read(&response)) {
  }
  return reader->Finish();
}

TEST_F(ReplayServiceTest, BatchesAboveTheCapAreRefusedBeforeAnythingIsBuilt) {
  Start({"replay.max_sample_batch=8", "learner.batch_size=4"});
  std::vector<hanabi_sad::Episode> batch;
  for (uint64_t i = 0; i < 10; ++i) batch.push_back(Make("a", i));
  Insert({batch});
  EXPECT_TRUE(SampleStatus(*stub_, 8).ok());
  const grpc::Status refused = SampleStatus(*stub_, 9);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(refused.error_message(), HasSubstr("replay.max_sample_batch"));
  EXPECT_EQ(Stats().sampled(), 8) << "the refused batch drew nothing";
}

TEST_F(ReplayServiceTest, ABatchThatBreaksTheRateLimitersRuleIsRefusedNotLeftWaiting) {
  // A batch larger than the band (tolerance < batch + samples per insert) and the next insert
  // would each wait for the other forever.
  Start({"replay.samples_per_insert=1", "replay.samples_per_insert_tolerance=10",
         "learner.batch_size=4"});
  Insert({{Make("a", 0), Make("a", 1), Make("a", 2), Make("a", 3), Make("a", 4)}});
  const grpc::Status refused = SampleStatus(*stub_, 10);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(refused.error_message(), HasSubstr("batch_size 10 with replay.samples_per_insert 1"));
  EXPECT_THAT(refused.error_message(), HasSubstr("replay.samples_per_insert_tolerance >= 11"));
  EXPECT_TRUE(SampleStatus(*stub_, 4).ok());
}

TEST_F(ReplayServiceTest, ABatchOverTheMessageLimitIsRefusedWhileBeingBuilt) {
  // Hanabi-Full episodes of about 60 moves are about 20 KB: 64 of them pass 1 MiB.
  Start({"game.preset=Hanabi-Full", "replay.max_message_bytes=1048576",
         "replay.max_sample_batch=128"});
  HanabiEnvOptions options;  // the default game's: Hanabi-Full, 2 players, SAD observations
  options.params.players = 2;
  options.params.seed = 3;
  auto env = *HanabiEnv::Create(options);
  std::vector<hanabi_sad::Episode> batch;
  for (uint64_t i = 0; i < 64; ++i)
    batch.push_back(test_support::RecordLongEpisode(env.get(), &rng_, "a", i));
  Insert({std::vector<hanabi_sad::Episode>(batch.begin(), batch.begin() + 32),
          std::vector<hanabi_sad::Episode>(batch.begin() + 32, batch.end())});
  EXPECT_TRUE(SampleStatus(*stub_, 4).ok());
  const grpc::Status refused = SampleStatus(*stub_, 128);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(refused.error_message(), HasSubstr("replay.max_message_bytes"));
}

TEST_F(ReplayServiceTest, InsertStreamsBeyondTheirQuotaNeverLockTheLearnerOut) {
  Start({"replay.max_insert_streams=2", "replay.max_sample_streams=1"});
  Insert({{Make("a", 0), Make("a", 1), Make("a", 2), Make("a", 3)}});  // enough to sample
  // Two open insert streams, each with one exchange done so the server holds them.
  grpc::ClientContext c1, c2, c3;
  auto s1 = stub_->InsertEpisodes(&c1);
  auto s2 = stub_->InsertEpisodes(&c2);
  hanabi_sad::InsertEpisodesResponse response;
  for (auto* stream : {s1.get(), s2.get()}) {
    InsertEpisodesRequest request;
    *request.add_episodes() = Make("held", stream == s1.get() ? 0 : 1);
    ASSERT_TRUE(stream->Write(request));
    ASSERT_TRUE(stream->Read(&response));
  }
  auto s3 = stub_->InsertEpisodes(&c3);
  EXPECT_FALSE(s3->Read(&response));
  const grpc::Status refused = s3->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(refused.error_message(), HasSubstr("replay.max_insert_streams"));
  // The learner's stream has a quota of its own: actors holding every insert stream (as after
  // a replay restart, when they reconnect first) cannot keep it out.
  EXPECT_TRUE(SampleStatus(*stub_, 1).ok());
  // A second sample stream while one is open is beyond its quota.
  grpc::ClientContext held;
  hanabi_sad::SampleEpisodesRequest forever;
  forever.set_batch_size(1);
  auto reader = stub_->SampleEpisodes(&held, forever);
  hanabi_sad::SampleEpisodesResponse batch;
  ASSERT_TRUE(reader->Read(&batch));
  const grpc::Status second = SampleStatus(*stub_, 1);
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(second.error_message(), HasSubstr("replay.max_sample_streams"));
  held.TryCancel();
  while (reader->Read(&batch)) {
  }
  (void)reader->Finish();
  // Closing an insert stream makes room for another (the server untracks it when its handler
  // returns, before the client sees the stream's status).
  s1->WritesDone();
  ASSERT_TRUE(s1->Finish().ok());
  const std::vector<hanabi_sad::InsertResult> results = Insert({{Make("after", 0)}});
  ASSERT_EQ(results.size(), 1u);
  EXPECT_EQ(results[0].error_code(), 0);
  s2->WritesDone();
  EXPECT_TRUE(s2->Finish().ok());
}

// A channel of its own to the server's port: a connection of its own (gRPC shares one between
// channels of equal arguments).
std::unique_ptr<hanabi_sad::ReplayService::Stub> OwnConnection(int port, int id) {
  grpc::ChannelArguments args = ClientChannelArguments(64 << 20);
  args.SetInt("hanabi.test_connection", id);
  return hanabi_sad::ReplayService::NewStub(grpc::CreateCustomChannel(
      absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials(), args));
}

// One exchange on a new stream (so the server holds it); false when it was refused.
bool OpenHeld(hanabi_sad::ReplayService::Stub& stub, grpc::ClientContext* context,
              std::unique_ptr<grpc::ClientReaderWriter<InsertEpisodesRequest,
                                                       InsertEpisodesResponse>>* stream,
              const hanabi_sad::Episode& episode) {
  *stream = stub.InsertEpisodes(context);
  InsertEpisodesRequest request;
  *request.add_episodes() = episode;
  InsertEpisodesResponse response;
  return (*stream)->Write(request) && (*stream)->Read(&response);
}

TEST_F(ReplayServiceTest, OneHolderOfTheActorTokenCannotHogTheInsertStreams) {
  // 256 streams opened over one connection (one client, one channel), then held idle: only
  // replay.max_insert_streams_per_connection of them are taken, and an actor on a connection
  // of its own still inserts. Before, a quota of 256 streams for the whole server was taken
  // by them, and every actor was refused until they closed: never.
  Start({"replay.max_insert_streams_per_connection=4", "replay.max_insert_streams=64"});
  auto hog = OwnConnection(server_->port(), 1);
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<
      grpc::ClientReaderWriter<InsertEpisodesRequest, InsertEpisodesResponse>>>
      streams;
  int held = 0;
  for (int i = 0; i < 256; ++i) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    streams.emplace_back();
    if (OpenHeld(*hog, contexts.back().get(), &streams.back(), Make("hog", i))) ++held;
  }
  EXPECT_EQ(held, 4);
  EXPECT_EQ(Stats().insert_streams(), 4);
  auto actor = OwnConnection(server_->port(), 2);
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<InsertEpisodesRequest, InsertEpisodesResponse>> mine;
  EXPECT_TRUE(OpenHeld(*actor, &context, &mine, Make("actor", 0)))
      << "an actor is locked out by another client's streams";
  mine->WritesDone();
  EXPECT_TRUE(mine->Finish().ok());
  for (auto& c : contexts) c->TryCancel();
}

TEST_F(ReplayServiceTest, IdleInsertStreamsEndAndFreeTheirPlace) {
  // Streams that send nothing end after replay.insert_stream_idle_s, so abandoned or idle
  // ones never hold the quota for good.
  Start({"replay.insert_stream_idle_s=1", "replay.max_insert_streams=2"});
  auto stub = OwnConnection(server_->port(), 1);
  grpc::ClientContext c1, c2;
  std::unique_ptr<grpc::ClientReaderWriter<InsertEpisodesRequest, InsertEpisodesResponse>> s1, s2;
  ASSERT_TRUE(OpenHeld(*stub, &c1, &s1, Make("idle", 0)));
  ASSERT_TRUE(OpenHeld(*stub, &c2, &s2, Make("idle", 1)));
  EXPECT_EQ(Stats().insert_streams(), 2);
  PollUntil(
      absl::Seconds(10), [&] { return Stats().insert_streams() == 0; }, absl::Milliseconds(50));
  const hanabi_sad::ReplayStats stats = Stats();
  EXPECT_EQ(stats.insert_streams(), 0);
  EXPECT_EQ(stats.insert_streams_idled(), 2);
  InsertEpisodesResponse response;
  EXPECT_FALSE(s1->Read(&response)) << "the idle stream ended";
  // Its status (UNAVAILABLE, saying why) or the cancellation that follows it, whichever
  // reaches the client first.
  const grpc::Status ended = s1->Finish();
  EXPECT_TRUE(ended.error_code() == grpc::StatusCode::CANCELLED ||
              (ended.error_code() == grpc::StatusCode::UNAVAILABLE &&
               ended.error_message().find("sent nothing for") != std::string::npos))
      << ended.error_code() << " " << ended.error_message();
  (void)s2->Read(&response);
  (void)s2->Finish();
  // Their places are free: new streams are taken.
  EXPECT_EQ(Insert({{Make("after", 0)}}).size(), 1u);
}

TEST_F(ReplayServiceTest, ANewerStreamOfTheSameActorProcessEndsTheOlder) {
  // An actor that reconnects leaves its old stream half-open or dead; one stream per actor
  // process (its actor_id and incarnation) keeps it from holding a place.
  grpc::ClientContext old_context, new_context;
  old_context.AddMetadata(kInsertStreamOwnerMetadata, InsertStreamOwner("actor-7", 0xabc));
  new_context.AddMetadata(kInsertStreamOwnerMetadata, InsertStreamOwner("actor-7", 0xabc));
  std::unique_ptr<grpc::ClientReaderWriter<InsertEpisodesRequest, InsertEpisodesResponse>> older,
      newer;
  ASSERT_TRUE(OpenHeld(*stub_, &old_context, &older, Make("actor-7", 0)));
  ASSERT_TRUE(OpenHeld(*stub_, &new_context, &newer, Make("actor-7", 1)));
  InsertEpisodesResponse response;
  EXPECT_FALSE(older->Read(&response));
  const grpc::Status ended = older->Finish();
  EXPECT_TRUE(ended.error_code() == grpc::StatusCode::CANCELLED ||
              ended.error_code() == grpc::StatusCode::ABORTED)
      << ended.error_code() << " " << ended.error_message();
  EXPECT_EQ(Stats().insert_streams_replaced(), 1);
  EXPECT_EQ(Stats().insert_streams(), 1);
  // Another incarnation (a new process under the same actor_id) is another owner.
  grpc::ClientContext other_context;
  other_context.AddMetadata(kInsertStreamOwnerMetadata, InsertStreamOwner("actor-7", 0xdef));
  std::unique_ptr<grpc::ClientReaderWriter<InsertEpisodesRequest, InsertEpisodesResponse>> other;
  ASSERT_TRUE(OpenHeld(*stub_, &other_context, &other, Make("actor-7", 2)));
  EXPECT_EQ(Stats().insert_streams(), 2);
  for (auto* s : {newer.get(), other.get()}) {
    s->WritesDone();
    EXPECT_TRUE(s->Finish().ok());
  }
}

TEST_F(ReplayServiceTest, PrioritiesAboveTheBoundAreRefusedAndNothingChanges) {
  Insert({{Make("a", 0), Make("a", 1)}});
  grpc::ClientContext context;
  hanabi_sad::UpdatePrioritiesRequest request;
  request.add_keys(0);
  request.add_keys(1);
  request.add_priorities(0.5);
  request.add_priorities(ReplayServiceImpl::kMaxPriority * 10);
  hanabi_sad::UpdatePrioritiesResponse response;
  const grpc::Status refused = stub_->UpdatePriorities(&context, request, &response);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(refused.error_message(), HasSubstr("exceeds"));
  EXPECT_EQ(Stats().priority_updates(), 0);
  for (double bad : {std::nan(""), -1.0, std::numeric_limits<double>::infinity()}) {
    grpc::ClientContext c;
    request.set_priorities(1, bad);
    EXPECT_EQ(stub_->UpdatePriorities(&c, request, &response).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT)
        << bad;
  }
  EXPECT_EQ(Stats().priority_updates(), 0);
}

TEST(ReplayServerCreateTest, ACorruptCheckpointIsRefusedAndLeftAsItWas) {
  const std::string path = ::testing::TempDir() + "/corrupt_replay.ckpt";
  const std::string junk = "HSADRPL\x01 this is no checkpoint";
  std::ofstream(path, std::ios::binary) << junk;
  auto config = ResolveRunConfig(
      "", {"game.preset=Hanabi-Very-Small", "replay.capacity=128", "replay.min_size_to_sample=1",
           "replay.listen_address=127.0.0.1:0", "replay.checkpoint_path=" + path});
  ASSERT_TRUE(config.ok());
  auto server = ReplayServer::Create(*config);
  EXPECT_EQ(server.status().code(), absl::StatusCode::kDataLoss);
  std::ifstream in(path, std::ios::binary);
  const std::string after((std::istreambuf_iterator<char>(in)), {});
  EXPECT_EQ(after, junk) << "the refused checkpoint was overwritten";
}

TEST_F(ReplayServiceTest, ManyConcurrentWritersAllLand) {
  constexpr int kWriters = 8;
  constexpr int kEach = 6;
  std::vector<std::vector<hanabi_sad::Episode>> episodes(kWriters);
  for (int w = 0; w < kWriters; ++w) {
    for (int i = 0; i < kEach; ++i) episodes[w].push_back(Make(absl::StrCat("w", w), i));
  }
  std::vector<std::vector<hanabi_sad::InsertResult>> results(kWriters);
  std::vector<std::thread> threads;
  for (int w = 0; w < kWriters; ++w) {
    threads.emplace_back([&, w] {
      for (const auto& e : episodes[w]) {
        auto r = Insert({{e}});
        results[w].insert(results[w].end(), r.begin(), r.end());
      }
    });
  }
  for (auto& t : threads) t.join();
  std::set<uint64_t> keys;
  for (const auto& r : results) {
    for (const auto& result : r) keys.insert(result.key());
  }
  EXPECT_EQ(keys.size(), static_cast<size_t>(kWriters * kEach));
  EXPECT_EQ(Stats().size(), kWriters * kEach);
}

TEST_F(ReplayServiceTest, SixtyFourOpenInsertStreamsWhileTheLearnerSamples) {
  Insert({{Make("seed", 0), Make("seed", 1), Make("seed", 2), Make("seed", 3)}});
  constexpr int kStreams = 64;
  constexpr int kBatchesWhileOpen = 20;
  std::vector<hanabi_sad::Episode> episodes;
  for (int i = 0; i < kStreams; ++i) episodes.push_back(Make(absl::StrCat("actor", i), 0));
  absl::Mutex mu;
  int batches = 0;    // guarded by mu
  int acked = 0;      // guarded by mu
  bool done = false;  // guarded by mu
  grpc::ClientContext sample_context;
  std::thread sampler([&] {
    hanabi_sad::SampleEpisodesRequest request;
    request.set_batch_size(8);
    auto reader = stub_->SampleEpisodes(&sample_context, request);
    hanabi_sad::SampleEpisodesResponse response;
    while (reader->Read(&response)) {
      absl::MutexLock lock(&mu);
      ++batches;
      if (done) break;
    }
    sample_context.TryCancel();
    while (reader->Read(&response)) {
    }
    reader->Finish();
  });
  // Every stream is opened, inserts and is acknowledged, and then stays open until the sampler
  // has delivered kBatchesWhileOpen more batches: 64 open insert streams must not stall it.
  auto* opened = new absl::Barrier(kStreams);  // deleted by the thread Block() picks
  std::vector<std::thread> actors;
  int batches_at_ack = 0;
  for (int i = 0; i < kStreams; ++i) {
    actors.emplace_back([&, i] {
      grpc::ClientContext context;
      auto stream = stub_->InsertEpisodes(&context);
      if (opened->Block()) delete opened;
      InsertEpisodesRequest request;
      *request.add_episodes() = episodes[i];
      InsertEpisodesResponse response;
      if (stream->Write(request) && stream->Read(&response) &&
          response.results(0).error_code() == 0) {
        absl::MutexLock lock(&mu);
        if (++acked == kStreams) batches_at_ack = batches;
      }
      {
        absl::MutexLock lock(&mu);
        auto enough = [&] {
          return acked == kStreams && batches >= batches_at_ack + kBatchesWhileOpen;
        };
        mu.AwaitWithTimeout(absl::Condition(&enough), absl::Seconds(60));
      }
      stream->WritesDone();
      EXPECT_TRUE(stream->Finish().ok());
    });
  }
  for (auto& t : actors) t.join();
  {
    absl::MutexLock lock(&mu);
    EXPECT_EQ(acked, kStreams);
    EXPECT_GE(batches, batches_at_ack + kBatchesWhileOpen) << "sampling stalled";
    done = true;
  }
  sampler.join();
  EXPECT_EQ(Stats().size(), kStreams + 4);
}

TEST_F(ReplayServiceTest, TheRateLimiterHoldsInsertsAndSamplesBackAndReleasesThem) {
  // Band for 2 * inserted - sampled: 2 * 4 +/- 4 = [4, 12] after a warm-up of 4.
  Start({"replay.samples_per_insert=2", "replay.samples_per_insert_tolerance=4",
         "learner.batch_size=2"});
  std::vector<hanabi_sad::Episode> episodes;
  for (uint64_t i = 0; i < 7; ++i) episodes.push_back(Make("a", i));
  // Inserts: the 7th would make 14 > 12, so the stream's acknowledgement is held back...
  grpc::ClientContext insert_context;
  insert_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  auto inserts = stub_->InsertEpisodes(&insert_context);
  InsertEpisodesRequest request;
  for (const auto& e : episodes) *request.add_episodes() = e;
  ASSERT_TRUE(inserts->Write(request));
  ASSERT_TRUE(PollUntil(
      absl::Seconds(30),
      [&] {
        const auto s = Stats();
        return s.inserted() == 6 && s.insert_wait_s() > 0;
      },
      absl::Milliseconds(10)));
  // ... until a sample of 2 makes room (7 * 2 - 2 = 12).
  hanabi_sad::SampleEpisodesRequest sample;
  sample.set_batch_size(2);
  sample.set_max_batches(1);
  {
    grpc::ClientContext context;
    auto reader = stub_->SampleEpisodes(&context, sample);
    hanabi_sad::SampleEpisodesResponse batch;
    ASSERT_TRUE(reader->Read(&batch));
    EXPECT_TRUE(reader->Finish().ok());
  }
  InsertEpisodesResponse response;
  ASSERT_TRUE(inserts->Read(&response));
  EXPECT_EQ(response.results_size(), 7);
  EXPECT_EQ(Stats().inserted(), 7);

  // Samples: from 14 - 2 = 12 four more batches of 2 reach 4; a fifth waits for an insert.
  grpc::ClientContext sample_context;
  sample_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  sample.set_max_batches(5);
  auto reader = stub_->SampleEpisodes(&sample_context, sample);
  hanabi_sad::SampleEpisodesResponse batch;
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(reader->Read(&batch)) << i;
  ASSERT_TRUE(PollUntil(
      absl::Seconds(30), [&] { return Stats().sample_wait_s() > 0; }, absl::Milliseconds(10)));
  EXPECT_EQ(Stats().sampled(), 10);
  request.Clear();
  *request.add_episodes() = Make("a", 7);  // 16 - 10 = 6: the fifth batch may go
  ASSERT_TRUE(inserts->Write(request));
  ASSERT_TRUE(inserts->Read(&response));
  ASSERT_TRUE(reader->Read(&batch));
  EXPECT_TRUE(reader->Finish().ok());
  inserts->WritesDone();
  EXPECT_TRUE(inserts->Finish().ok());
  EXPECT_DOUBLE_EQ(Stats().samples_per_insert(), 12.0 / 8);
}

TEST_F(ReplayServiceTest, ShutdownEndsOpenStreamsWithCancelled) {
  Insert({{Make("a", 0)}});  // below min_size_to_sample: the sampler below waits
  grpc::ClientContext sample_context, insert_context;
  hanabi_sad::SampleEpisodesRequest request;
  request.set_batch_size(2);
  auto sampler = stub_->SampleEpisodes(&sample_context, request);
  auto inserter = stub_->InsertEpisodes(&insert_context);
  InsertEpisodesRequest insert;
  *insert.add_episodes() = Make("a", 1);
  ASSERT_TRUE(inserter->Write(insert));
  InsertEpisodesResponse ack;
  ASSERT_TRUE(inserter->Read(&ack));
  ASSERT_TRUE(server_->Shutdown().ok());
  // Each stream is cancelled before the server closes its transports; over the in-process
  // channel a client may see the transport's close (UNAVAILABLE) first. Both say "retry".
  auto ended = [](const grpc::Status& status) {
    return status.error_code() == grpc::StatusCode::CANCELLED ||
           status.error_code() == grpc::StatusCode::UNAVAILABLE;
  };
  hanabi_sad::SampleEpisodesResponse response;
  EXPECT_FALSE(sampler->Read(&response));
  const grpc::Status sampling = sampler->Finish();
  EXPECT_TRUE(ended(sampling)) << sampling.error_code() << " " << sampling.error_message();
  EXPECT_FALSE(inserter->Read(&ack));
  const grpc::Status inserting = inserter->Finish();
  EXPECT_TRUE(ended(inserting)) << inserting.error_code() << " " << inserting.error_message();
}

TEST_F(ReplayServiceTest, ServesItsConfigAndTheHealthService) {
  grpc::ClientContext context;
  hanabi_sad::GetConfigResponse response;
  ASSERT_TRUE(stub_->GetConfig(&context, {}, &response).ok());
  EXPECT_EQ(response.config().game().preset(), "Hanabi-Very-Small");
  EXPECT_EQ(response.config().replay().capacity(), 128);
  EXPECT_EQ(Stats().capacity(), 128);
  // grpc.health.v1.Health/Check of the whole server (an empty request): SERVING is field 1 = 1,
  // the bytes 08 01 (generic bytes spare a copy of health.proto, as health_probe does).
  grpc::GenericStub health(channel_);
  grpc::ClientContext health_context;
  grpc::Slice empty(std::string{});
  grpc::ByteBuffer request(&empty, 1), reply;
  absl::Notification done;
  grpc::Status status;
  health.UnaryCall(&health_context, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request,
                   &reply, [&](grpc::Status s) {
                     status = std::move(s);
                     done.Notify();
                   });
  done.WaitForNotification();
  ASSERT_TRUE(status.ok()) << status.error_message();
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(reply.Dump(&slices).ok());
  std::string bytes;
  for (const grpc::Slice& slice : slices) {
    bytes.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
  }
  EXPECT_EQ(bytes, std::string("\x08\x01", 2));
}

TEST_F(ReplayServiceTest, RestartRestoresEveryEpisodeAndPriority) {
  const std::string path = ::testing::TempDir() + "/service_restart.ckpt";
  std::remove(path.c_str());
  server_.reset();
  Start({"replay.checkpoint_path=" + path});
  Insert({{Make("a", 0), Make("a", 1), Make("a", 2), Make("a", 3)}});
  ASSERT_TRUE(server_->Shutdown().ok());
  server_.reset();
  Start({"replay.checkpoint_path=" + path});
  EXPECT_EQ(Stats().size(), 4);
  EXPECT_TRUE(Insert({{Make("a", 3)}})[0].duplicate());
  // Another game refuses the checkpoint and does not start.
  server_.reset();
  auto other = ResolveRunConfig(
      "", {"game.preset=Hanabi-Small", "replay.capacity=128", "replay.min_size_to_sample=4",
           "replay.listen_address=127.0.0.1:0", "replay.checkpoint_path=" + path});
  ASSERT_TRUE(other.ok());
  auto refused = ReplayServer::Create(*other);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace hanabi::replay
