#include "learner/status_format.h"

#include <charconv>
#include <cmath>
#include <optional>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/string_view.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/util/json_util.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

constexpr absl::string_view kMetricPrefix = "hanabi_learner";

// What the descriptor cannot say about a field: its metric's name when that is not the field's
// (for a message field, the prefix of its fields' names), its HELP text, whether it is a counter,
// and for a repeated number the name of the label that holds the index. A field not listed here
// is a gauge under its own name with its full name as HELP.
struct FieldInfo {
  absl::string_view field;  // the field's full name
  absl::string_view name;   // empty: the field's name
  absl::string_view help;
  bool counter;
  absl::string_view index_label;  // empty: "index"
};

constexpr FieldInfo kFieldInfo[] = {
    {"hanabi_sad.LearnerStatus.updates", "", "Training updates (gradient steps) done.", true, ""},
    {"hanabi_sad.LearnerStatus.updates_per_s", "", "Training updates per second.", false, ""},
    {"hanabi_sad.LearnerStatus.samples_per_s", "", "Episodes trained on per second.", false, ""},
    {"hanabi_sad.LearnerStatus.loss", "", "Loss of the latest update.", false, ""},
    {"hanabi_sad.LearnerStatus.mean_q", "", "Mean Q value of the latest batch.", false, ""},
    {"hanabi_sad.LearnerStatus.grad_norm", "", "Gradient norm of the latest update.", false, ""},
    {"hanabi_sad.LearnerStatus.mean_priority", "", "Mean priority of the latest batch.", false, ""},
    {"hanabi_sad.LearnerStatus.replay_size", "", "Episodes held by the replay server.", false, ""},
    {"hanabi_sad.LearnerStatus.weights_version", "",
     "Newest published weights version: the update count it was published at (-1 before the "
     "first).",
     false, ""},
    {"hanabi_sad.LearnerStatus.waiting_for_data", "",
     "Share of the training thread's time spent waiting for data.", false, ""},
    {"hanabi_sad.LearnerStatus.uptime_s", "", "Seconds since the learner started.", false, ""},
    {"hanabi_sad.LearnerStatus.actors", "actor", "", false, ""},
    {"hanabi_sad.ActorSeen.seconds_ago", "last_seen_seconds",
     "Seconds since the actor last asked for weights.", false, ""},
    {"hanabi_sad.ActorSeen.steps_per_s", "steps_per_s",
     "Environment steps per second the actor last reported.", false, ""},
    {"hanabi_sad.ActorSeen.weights_version", "",
     "The weights version the actor holds (-1: none of this learner's).", false, ""},
    {"hanabi_sad.ActorSeen.actor_index", "",
     "The exploration slot the actor leases (-1: placed by hand).", false, ""},
    // Not hanabi_learner_actor_steps_per_s: that is each actor's figure (ActorSeen).
    {"hanabi_sad.LearnerStatus.actor_steps_per_s", "actors_steps_per_s",
     "Environment steps per second of the actors seen in the last 30 seconds.", false, ""},
    {"hanabi_sad.LearnerStatus.replay_insert_rate", "",
     "Episodes per second inserted into the replay server.", false, ""},
    {"hanabi_sad.LearnerStatus.replay_sample_rate", "",
     "Episodes per second sampled from the replay server.", false, ""},
    {"hanabi_sad.LearnerStatus.last_evaluation", "eval", "", false, ""},
    {"hanabi_sad.LearnerStatus.data_lag_versions", "",
     "Weights versions between the policy that played the latest batch and the newest.", false, ""},
    {"hanabi_sad.LearnerStatus.replay_samples_per_insert", "",
     "Episodes sampled per episode inserted in the replay since it started.", false, ""},
    {"hanabi_sad.LearnerStatus.replay_insert_wait_s", "",
     "Seconds inserts waited on the replay's rate limiter.", true, ""},
    {"hanabi_sad.LearnerStatus.replay_sample_wait_s", "",
     "Seconds samples waited on the replay's rate limiter.", true, ""},
    {"hanabi_sad.LearnerStatus.weights_pulls", "",
     "GetWeights answers that carried weights since the start.", true, ""},
    {"hanabi_sad.LearnerStatus.weights_bytes_served", "",
     "Bytes of weights sent to actors since the start (serialized, before gRPC's framing).", true,
     ""},
    {"hanabi_sad.LearnerStatus.skipped_nonfinite_steps", "",
     "Training steps skipped because their loss or gradient norm was not finite.", true, ""},
    {"hanabi_sad.LearnerStatus.checkpoints_failed", "", "Checkpoints that failed to be written.",
     true, ""},
    {"hanabi_sad.LearnerStatus.checkpoint_failing_s", "",
     "Seconds checkpoints have failed in a row (0 while the latest succeeded).", false, ""},
    {"hanabi_sad.Evaluation.mean_score", "", "Mean score of the latest greedy evaluation.", false,
     ""},
    {"hanabi_sad.Evaluation.sem", "", "Standard error of the latest evaluation's mean score.",
     false, ""},
    {"hanabi_sad.Evaluation.perfect_rate", "",
     "Share of the latest evaluation's games with the maximum score.", false, ""},
    {"hanabi_sad.Evaluation.games", "", "Games played by the latest evaluation.", false, ""},
    {"hanabi_sad.Evaluation.at_update", "", "Update count of the weights last evaluated.", false,
     ""},
    {"hanabi_sad.Evaluation.at_uptime_s", "", "Learner uptime when the latest evaluation ended.",
     false, ""},
    {"hanabi_sad.Evaluation.score_histogram", "",
     "Games of the latest evaluation that ended with each score.", false, "score"},
};

const FieldInfo* InfoFor(const FieldDescriptor* field) {
  for (const FieldInfo& info : kFieldInfo) {
    if (info.field == field->full_name()) return &info;
  }
  return nullptr;
}

std::string MetricName(absl::string_view prefix, const FieldDescriptor* field) {
  const FieldInfo* info = InfoFor(field);
  return absl::StrCat(prefix, "_",
                      info != nullptr && !info->name.empty() ? info->name : field->name());
}

std::string IndexLabel(const FieldDescriptor* field) {
  const FieldInfo* info = InfoFor(field);
  return std::string(info != nullptr && !info->index_label.empty() ? info->index_label : "index");
}

// Prometheus writes values as Go's ParseFloat reads them; to_chars gives the shortest text that
// reads back to the same number.
template <typename T>
std::string FormatFloat(T value) {
  if (std::isnan(value)) return "NaN";
  if (std::isinf(value)) return value > 0 ? "+Inf" : "-Inf";
  char buffer[64];
  const std::to_chars_result result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

// A number field's value (element `index` of a repeated one, -1 for a singular one) as sample
// text; nullopt for a string field.
std::optional<std::string> NumberText(const Message& message, const FieldDescriptor* field,
                                      int index) {
  const Reflection* r = message.GetReflection();
  const bool rep = index >= 0;
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32:
      return absl::StrCat(rep ? r->GetRepeatedInt32(message, field, index)
                              : r->GetInt32(message, field));
    case FieldDescriptor::CPPTYPE_INT64:
      return absl::StrCat(rep ? r->GetRepeatedInt64(message, field, index)
                              : r->GetInt64(message, field));
    case FieldDescriptor::CPPTYPE_UINT32:
      return absl::StrCat(rep ? r->GetRepeatedUInt32(message, field, index)
                              : r->GetUInt32(message, field));
    case FieldDescriptor::CPPTYPE_UINT64:
      return absl::StrCat(rep ? r->GetRepeatedUInt64(message, field, index)
                              : r->GetUInt64(message, field));
    case FieldDescriptor::CPPTYPE_DOUBLE:
      return FormatFloat(rep ? r->GetRepeatedDouble(message, field, index)
                             : r->GetDouble(message, field));
    case FieldDescriptor::CPPTYPE_FLOAT:
      return FormatFloat(rep ? r->GetRepeatedFloat(message, field, index)
                             : r->GetFloat(message, field));
    case FieldDescriptor::CPPTYPE_BOOL:
      return (rep ? r->GetRepeatedBool(message, field, index) : r->GetBool(message, field)) ? "1"
                                                                                            : "0";
    case FieldDescriptor::CPPTYPE_ENUM:
      return absl::StrCat(rep ? r->GetRepeatedEnumValue(message, field, index)
                              : r->GetEnumValue(message, field));
    case FieldDescriptor::CPPTYPE_STRING:
    case FieldDescriptor::CPPTYPE_MESSAGE:
      break;
  }
  return std::nullopt;
}

std::string StringValue(const Message& message, const FieldDescriptor* field, int index) {
  const Reflection* r = message.GetReflection();
  return index >= 0 ? r->GetRepeatedString(message, field, index) : r->GetString(message, field);
}

using Labels = std::vector<std::pair<std::string, std::string>>;

std::string FormatLabels(const Labels& labels) {
  if (labels.empty()) return "";
  std::string text = "{";
  for (const auto& [name, value] : labels) {
    if (text.size() > 1) text += ",";
    absl::StrAppend(&text, name, "=\"",
                    absl::StrReplaceAll(value, {{"\\", "\\\\"}, {"\"", "\\\""}, {"\n", "\\n"}}),
                    "\"");
  }
  return text + "}";
}

// The metric families in the order of their first sample; Prometheus wants all samples of a
// family together, after its HELP and TYPE, and repeated messages would interleave them.
class Exposition {
 public:
  void Add(const std::string& name, const FieldDescriptor* field, const Labels& labels,
           const std::string& value) {
    const auto [it, inserted] = index_.try_emplace(name, families_.size());
    if (inserted) {
      const FieldInfo* info = InfoFor(field);
      const bool has_help = info != nullptr && !info->help.empty();
      families_.push_back({name,
                           std::string(has_help ? info->help : field->full_name()),
                           info != nullptr && info->counter,
                           {}});
    }
    families_[it->second].samples.push_back(
        absl::StrCat(name, FormatLabels(labels), " ", value, "\n"));
  }

  std::string Text() const {
    std::string text;
    for (const Family& family : families_) {
      absl::StrAppend(&text, "# HELP ", family.name, " ",
                      absl::StrReplaceAll(family.help, {{"\\", "\\\\"}, {"\n", "\\n"}}), "\n",
                      "# TYPE ", family.name, " ", family.counter ? "counter" : "gauge", "\n");
      for (const std::string& sample : family.samples) text += sample;
    }
    return text;
  }

 private:
  struct Family {
    std::string name;
    std::string help;
    bool counter;
    std::vector<std::string> samples;
  };
  std::vector<Family> families_;
  absl::flat_hash_map<std::string, size_t> index_;
};

void AddScalar(const std::string& name, const FieldDescriptor* field, Labels labels,
               const Message& message, int index, Exposition* out) {
  if (std::optional<std::string> number = NumberText(message, field, index)) {
    out->Add(name, field, labels, *number);
    return;
  }
  labels.emplace_back(field->name(), StringValue(message, field, index));
  out->Add(name + "_info", field, labels, "1");
}

// An element of a repeated message is told apart by its string fields, or by its index when it
// has none.
Labels ElementLabels(const Message& element, const FieldDescriptor* field, int index,
                     Labels labels) {
  const Descriptor* descriptor = element.GetDescriptor();
  bool labelled = false;
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* f = descriptor->field(i);
    if (f->is_repeated() || f->cpp_type() != FieldDescriptor::CPPTYPE_STRING) continue;
    labels.emplace_back(f->name(), element.GetReflection()->GetString(element, f));
    labelled = true;
  }
  if (!labelled) labels.emplace_back(IndexLabel(field), absl::StrCat(index));
  return labels;
}

// Adds the samples of `message`'s fields, named under `prefix`. In an element of a repeated
// message (`in_element`) the singular string fields are already in `labels`.
void AddFields(const Message& message, absl::string_view prefix, const Labels& labels,
               bool in_element, Exposition* out) {
  const Descriptor* descriptor = message.GetDescriptor();
  const Reflection* reflection = message.GetReflection();
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* field = descriptor->field(i);
    const std::string name = MetricName(prefix, field);
    const bool is_message = field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE;
    if (field->is_repeated()) {
      for (int j = 0; j < reflection->FieldSize(message, field); ++j) {
        if (is_message) {
          const Message& element = reflection->GetRepeatedMessage(message, field, j);
          AddFields(element, name, ElementLabels(element, field, j, labels),
                    /*in_element=*/true, out);
        } else {
          Labels element_labels = labels;
          element_labels.emplace_back(IndexLabel(field), absl::StrCat(j));
          AddScalar(name, field, std::move(element_labels), message, j, out);
        }
      }
    } else if (field->has_presence() && !reflection->HasField(message, field)) {
      continue;  // an unset message (or optional field) has no samples
    } else if (is_message) {
      AddFields(reflection->GetMessage(message, field), name, labels, /*in_element=*/false, out);
    } else if (!(in_element && field->cpp_type() == FieldDescriptor::CPPTYPE_STRING)) {
      AddScalar(name, field, labels, message, -1, out);
    }
  }
}

}  // namespace

std::string StatusJson(const hanabi_sad::LearnerStatus& status) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string json;
  const auto result = google::protobuf::util::MessageToJsonString(status, &json, options);
  if (!result.ok()) {
    // Only an Any of an unknown type makes this fail, and LearnerStatus holds none; a status
    // page is not worth stopping the learner for, so say so and serve an empty object.
    spdlog::error("LearnerStatus to JSON: {}", result.ToString());
    return "{}\n";
  }
  return json;
}

std::string PrometheusText(const hanabi_sad::LearnerStatus& status) {
  Exposition exposition;
  AddFields(status, kMetricPrefix, /*labels=*/{}, /*in_element=*/false, &exposition);
  return exposition.Text();
}

}  // namespace hanabi::learner
