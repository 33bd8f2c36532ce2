#include "actor/inference_batcher.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/model/torch_error.h"
#include "spdlog/spdlog.h"

namespace hanabi::actor {

InferenceBatcher::InferenceBatcher(R2d2Net net, torch::Device device,
                                   InferenceBatcherOptions options)
    : net_(std::move(net)),
      device_(device),
      options_(std::move(options)),
      version_(options_.weights_version) {
  net_->to(device_);
  net_->eval();
  for (const auto& item : net_->named_parameters()) {
    shapes_[item.key()] =
        std::vector<int64_t>(item.value().sizes().begin(), item.value().sizes().end());
  }
  thread_ = std::thread([this] { Loop(); });
}

InferenceBatcher::~InferenceBatcher() {
  Close();
  thread_.join();
}

void InferenceBatcher::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
}

absl::StatusOr<InferenceReply> InferenceBatcher::Infer(InferenceRequest request) {
  std::future<absl::StatusOr<InferenceReply>> reply;
  {
    absl::MutexLock lock(&mu_);
    if (closed_) return absl::CancelledError("the inference batcher is closed");
    pending_.push_back({std::move(request), {}});
    reply = pending_.back().reply.get_future();
  }
  if (reply.wait_for(absl::ToChronoMilliseconds(options_.reply_deadline)) !=
      std::future_status::ready) {
    return absl::DeadlineExceededError(
        absl::StrCat("no forward pass within ", absl::FormatDuration(options_.reply_deadline)));
  }
  return reply.get();
}

absl::Status InferenceBatcher::SetWeights(VersionedWeights weights) {
  // Checked here, on the caller's thread, against the shapes taken at construction, so a bad
  // version never reaches the batcher thread.
  if (weights.tensors.size() != shapes_.size()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "weights v", weights.version, " have ", weights.tensors.size(),
        " tensors; this actor's network has ", shapes_.size(), " (another game or architecture)"));
  }
  for (const auto& t : weights.tensors) {
    auto it = shapes_.find(t.name());
    const std::vector<int64_t> shape(t.tensor().shape().begin(), t.tensor().shape().end());
    if (it == shapes_.end() || it->second != shape) {
      return absl::FailedPreconditionError(
          absl::StrCat("weights v", weights.version, " tensor '", t.name(),
                       "' does not fit this actor's network (another game or architecture)"));
    }
  }
  if (absl::Status s = CheckWeightsFinite(weights.tensors); !s.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("weights v", weights.version, " refused: ", s.message()));
  }
  absl::MutexLock lock(&mu_);
  new_weights_ = std::move(weights);
  return absl::OkStatus();
}

int64_t InferenceBatcher::weights_version() const {
  absl::MutexLock lock(&mu_);
  return version_;
}

R2d2Hidden InferenceBatcher::InitialHidden(int64_t rows) const { return net_->InitialHidden(rows); }

InferenceBatcher::Stats InferenceBatcher::stats() const {
  absl::MutexLock lock(&mu_);
  return stats_;
}

void InferenceBatcher::Loop() {
  while (true) {
    std::vector<Pending> batch;
    std::optional<VersionedWeights> weights;
    {
      absl::MutexLock lock(&mu_);
      auto any = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return closed_ || !pending_.empty(); };
      mu_.Await(absl::Condition(&any));
      auto all = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
        return closed_ || static_cast<int>(pending_.size()) >= options_.clients;
      };
      mu_.AwaitWithTimeout(absl::Condition(&all), options_.max_wait);
      if (closed_) {
        for (Pending& p : pending_) p.reply.set_value(absl::CancelledError("batcher closed"));
        pending_.clear();
        return;
      }
      batch.swap(pending_);
      weights.swap(new_weights_);
    }
    if (weights) {  // between two passes
      absl::Status s;
      try {
        s = ImportWeights(weights->tensors, net_);
      } catch (const std::exception& e) {
        s = TorchError("importing weights", e);
      }
      if (s.ok()) {
        absl::MutexLock lock(&mu_);
        version_ = weights->version;
      } else {
        spdlog::error("weights v{} refused: {}", weights->version, std::string(s.message()));
      }
    }
    RunPass(batch);
  }
}

void InferenceBatcher::RunPass(std::vector<Pending>& batch) {
  std::vector<torch::Tensor> obs, legal, h, c;
  std::vector<int64_t> rows;
  for (Pending& p : batch) {
    obs.push_back(p.request.obs);
    legal.push_back(p.request.legal);
    h.push_back(p.request.hidden.h);
    c.push_back(p.request.hidden.c);
    rows.push_back(p.request.obs.size(0));
  }
  int64_t version;
  {
    absl::MutexLock lock(&mu_);
    version = version_;
  }
  const absl::Time start = absl::Now();
  // Replies given so far: a failure part-way through answers only the rest (a promise takes
  // one value).
  size_t answered = 0;
  try {
    torch::NoGradGuard no_grad;
    const torch::Tensor x = torch::cat(obs, 0).to(device_).unsqueeze(0);       // [1, N, O]
    const torch::Tensor mask = torch::cat(legal, 0).to(device_).unsqueeze(0);  // [1, N, A]
    const R2d2Hidden in{torch::cat(h, 1), torch::cat(c, 1)};
    if (options_.before_pass) options_.before_pass();
    // The acting pass: with skip_connect, the actions are the reference's act's; the initial
    // priorities then come from the same pass's Q (the learner's come from the training pass).
    R2d2Output out = net_->Forward(x, in, mask, Pass::kActing);
    const torch::Tensor q = out.q.squeeze(0).to(torch::kCPU).contiguous();
    const int64_t pass_ns = absl::ToInt64Nanoseconds(absl::Now() - start);
    std::vector<InferenceReply> replies(batch.size());
    int64_t offset = 0;
    for (size_t i = 0; i < batch.size(); ++i) {
      const int64_t n = rows[i];
      replies[i].q = q.narrow(0, offset, n);
      replies[i].hidden = {out.hidden.h.narrow(1, offset, n), out.hidden.c.narrow(1, offset, n)};
      replies[i].weights_version = version;
      offset += n;
    }
    {
      absl::MutexLock lock(&mu_);
      ++stats_.passes;
      stats_.pass_ns += pass_ns;
      stats_.rows += offset;
      stats_.requests += static_cast<int64_t>(batch.size());
    }
    // Counted before answered: a client holding its reply finds its pass in stats().
    for (; answered < batch.size(); ++answered) {
      batch[answered].reply.set_value(std::move(replies[answered]));
    }
  } catch (const std::exception& e) {
    const absl::Status error = TorchError("forward pass", e);
    for (; answered < batch.size(); ++answered) batch[answered].reply.set_value(error);
  }
}

}  // namespace hanabi::actor
