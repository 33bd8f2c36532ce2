// The learner's status (LearnerStatus in proto/learner_service.proto) as text for monitoring:
// JSON for people and scripts, the Prometheus text exposition format for a scraper. Both are
// built by walking the message's descriptor, so a field added to LearnerStatus, Evaluation or
// ActorSeen shows up in both without a change here. Pure functions; any thread.
#ifndef HANABI_SAD_LEARNER_STATUS_FORMAT_H_
#define HANABI_SAD_LEARNER_STATUS_FORMAT_H_

#include <string>

#include "proto/learner_service.pb.h"

namespace hanabi::learner {

// Pretty-printed JSON in protobuf's JSON mapping with the .proto field names: every field is
// present, zeros and empty lists included; int64 values are strings and NaN is "NaN", as that
// mapping writes them, so JsonStringToMessage reads it back into a LearnerStatus.
// last_evaluation is absent until the first evaluation has finished, as in the message.
std::string StatusJson(const hanabi_sad::LearnerStatus& status);

// Prometheus text format 0.0.4: a # HELP and a # TYPE line and then the samples of each metric.
// A number field is a metric named hanabi_learner_<field>; a nested message's fields get its
// prefix (last_evaluation's are hanabi_learner_eval_*). An element of a repeated message is
// labelled by its string fields (hanabi_learner_actor_last_seen_seconds{actor_id="a0"}), an
// element of a repeated number by its index (hanabi_learner_eval_score_histogram{score="25"}),
// and a string field outside a repeated message is an info metric, <name>_info{<field>="..."} 1.
// `updates` is a counter, everything else a gauge. An unset message or an empty list has no
// samples, so the eval metrics appear with the first evaluation.
std::string PrometheusText(const hanabi_sad::LearnerStatus& status);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_STATUS_FORMAT_H_
