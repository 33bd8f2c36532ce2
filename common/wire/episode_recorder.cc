#include "common/wire/episode_recorder.h"

#include <cstring>

namespace hanabi {
namespace {

template <typename T>
void SetTensor(hanabi_sad::Tensor* t, hanabi_sad::DType dtype, std::initializer_list<int64_t> shape,
               const std::vector<T>& values) {
  t->set_dtype(dtype);
  for (int64_t d : shape) t->add_shape(d);
  t->set_data(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
}

}  // namespace

EpisodeRecorder::EpisodeRecorder(const Environment* env) : env_(env) {}

void EpisodeRecorder::Begin() {
  steps_ = 0;
  observations_.clear();
  legal_.clear();
  actions_.clear();
  greedy_.clear();
  aux_.clear();
  rewards_.clear();
}

void EpisodeRecorder::RecordStep(int action, int greedy_action) {
  const int players = env_->NumPlayers();
  const int words = env_->PackedObservationWords();
  const int aux = env_->AuxTargetSize();
  const int acting = env_->CurrentPlayer();
  const size_t base = observations_.size();
  observations_.resize(base + static_cast<size_t>(players) * words);
  aux_floats_.resize(aux);
  for (int p = 0; p < players; ++p) {
    env_->WritePackedObservation(p, absl::MakeSpan(observations_).subspan(base + p * words, words));
    legal_.push_back(env_->LegalActions(p));
    const bool acts = p == acting;
    actions_.push_back(static_cast<uint8_t>(acts ? action : env_->NoOpAction()));
    greedy_.push_back(static_cast<uint8_t>(acts ? greedy_action : env_->NoOpAction()));
    if (aux > 0) {
      env_->WriteAuxTargets(p, absl::MakeSpan(aux_floats_));
      for (int slot = 0; slot < aux / 3; ++slot) {
        uint8_t status = 3;  // empty slot
        for (int k = 0; k < 3; ++k) {
          if (aux_floats_[3 * slot + k] > 0.5f) status = static_cast<uint8_t>(k);
        }
        aux_.push_back(status);
      }
    }
  }
  ++steps_;
}

void EpisodeRecorder::RecordReward(float reward) { rewards_.push_back(reward); }

hanabi_sad::Episode EpisodeRecorder::Finish(const std::string& actor_id, uint64_t sequence,
                                            float initial_priority, int score, float epsilon,
                                            int64_t weights_version) {
  const int64_t t = steps_;
  const int64_t p = env_->NumPlayers();
  hanabi_sad::Episode e;
  e.set_actor_id(actor_id);
  e.set_sequence(sequence);
  e.set_num_players(static_cast<int32_t>(p));
  e.set_num_steps(static_cast<int32_t>(t));
  SetTensor(e.mutable_observations(), hanabi_sad::DTYPE_UINT64,
            {t, p, env_->PackedObservationWords()}, observations_);
  SetTensor(e.mutable_legal_masks(), hanabi_sad::DTYPE_UINT64, {t, p}, legal_);
  SetTensor(e.mutable_actions(), hanabi_sad::DTYPE_UINT8, {t, p}, actions_);
  SetTensor(e.mutable_greedy_actions(), hanabi_sad::DTYPE_UINT8, {t, p}, greedy_);
  if (env_->AuxTargetSize() > 0) {
    SetTensor(e.mutable_aux_targets(), hanabi_sad::DTYPE_UINT8, {t, p, env_->AuxTargetSize() / 3},
              aux_);
  }
  SetTensor(e.mutable_rewards(), hanabi_sad::DTYPE_FLOAT32, {t}, rewards_);
  e.set_initial_priority(initial_priority);
  e.set_score(score);
  e.set_epsilon(epsilon);
  e.set_weights_version(weights_version);
  Begin();
  return e;
}

hanabi_sad::Episode SeatSequence(const hanabi_sad::Episode& episode, int seat) {
  const int64_t t = episode.num_steps(), p = episode.num_players();
  // Row (step, seat) of a [T, P, ...] tensor of `row_bytes` per row, for every step.
  auto slice = [&](const hanabi_sad::Tensor& in, hanabi_sad::Tensor* out) {
    out->set_dtype(in.dtype());
    for (int i = 0; i < in.shape_size(); ++i) out->add_shape(i == 1 ? 1 : in.shape(i));
    const size_t row_bytes = in.data().size() / static_cast<size_t>(t * p);
    std::string data;
    data.reserve(row_bytes * t);
    for (int64_t s = 0; s < t; ++s) data.append(in.data(), (s * p + seat) * row_bytes, row_bytes);
    out->set_data(std::move(data));
  };
  hanabi_sad::Episode e;
  e.set_actor_id(episode.actor_id());
  e.set_sequence(episode.sequence());
  e.set_num_players(1);
  e.set_num_steps(episode.num_steps());
  e.set_seat(seat);
  slice(episode.observations(), e.mutable_observations());
  slice(episode.legal_masks(), e.mutable_legal_masks());
  slice(episode.actions(), e.mutable_actions());
  slice(episode.greedy_actions(), e.mutable_greedy_actions());
  if (episode.aux_targets().shape_size() > 0) {
    slice(episode.aux_targets(), e.mutable_aux_targets());
  }
  *e.mutable_rewards() = episode.rewards();
  e.set_initial_priority(episode.initial_priority());
  e.set_score(episode.score());
  e.set_epsilon(episode.epsilon());
  e.set_weights_version(episode.weights_version());
  return e;
}

}  // namespace hanabi
