#include "learner/status_format.h"

#include <cmath>
#include <map>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace hanabi::learner {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// Sets every field of `message`, each to its own non-zero value; repeated fields get two
// elements. Walks the descriptor, so a field added later is set too.
void FillEveryField(Message* message, int* next) {
  const Descriptor* descriptor = message->GetDescriptor();
  const Reflection* r = message->GetReflection();
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* f = descriptor->field(i);
    for (int element = 0; element < (f->is_repeated() ? 2 : 1); ++element) {
      const int v = ++*next;
      const bool rep = f->is_repeated();
      switch (f->cpp_type()) {
        case FieldDescriptor::CPPTYPE_INT32:
          rep ? r->AddInt32(message, f, v) : r->SetInt32(message, f, v);
          break;
        case FieldDescriptor::CPPTYPE_INT64:
          rep ? r->AddInt64(message, f, v) : r->SetInt64(message, f, v);
          break;
        case FieldDescriptor::CPPTYPE_UINT32:
          rep ? r->AddUInt32(message, f, v) : r->SetUInt32(message, f, v);
          break;
        case FieldDescriptor::CPPTYPE_UINT64:
          rep ? r->AddUInt64(message, f, v) : r->SetUInt64(message, f, v);
          break;
        case FieldDescriptor::CPPTYPE_DOUBLE:
          rep ? r->AddDouble(message, f, v + 0.5) : r->SetDouble(message, f, v + 0.5);
          break;
        case FieldDescriptor::CPPTYPE_FLOAT:
          rep ? r->AddFloat(message, f, v + 0.5f) : r->SetFloat(message, f, v + 0.5f);
          break;
        case FieldDescriptor::CPPTYPE_BOOL:
          rep ? r->AddBool(message, f, true) : r->SetBool(message, f, true);
          break;
        case FieldDescriptor::CPPTYPE_ENUM: {
          const int last = f->enum_type()->value(f->enum_type()->value_count() - 1)->number();
          rep ? r->AddEnumValue(message, f, last) : r->SetEnumValue(message, f, last);
          break;
        }
        case FieldDescriptor::CPPTYPE_STRING: {
          const std::string s = "s" + std::to_string(v);
          rep ? r->AddString(message, f, s) : r->SetString(message, f, s);
          break;
        }
        case FieldDescriptor::CPPTYPE_MESSAGE:
          FillEveryField(rep ? r->AddMessage(message, f) : r->MutableMessage(message, f), next);
          break;
      }
    }
  }
}

hanabi_sad::LearnerStatus EveryFieldSet() {
  hanabi_sad::LearnerStatus status;
  int next = 0;
  FillEveryField(&status, &next);
  return status;
}

// Expects `json` to hold every field of `descriptor`, nested messages and list elements too.
void ExpectEveryField(const nlohmann::json& json, const Descriptor* descriptor) {
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* f = descriptor->field(i);
    ASSERT_TRUE(json.contains(f->name())) << f->full_name() << " missing from\n" << json.dump(2);
    if (f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) continue;
    if (f->is_repeated()) {
      ASSERT_FALSE(json[f->name()].empty()) << f->full_name();
      for (const nlohmann::json& element : json[f->name()]) {
        ExpectEveryField(element, f->message_type());
      }
    } else {
      ExpectEveryField(json[f->name()], f->message_type());
    }
  }
}

TEST(StatusJsonTest, HasEveryFieldIncludingZeroOnes) {
  hanabi_sad::LearnerStatus status;
  status.mutable_last_evaluation();  // finished, all zeros
  status.add_actors();
  const nlohmann::json json = nlohmann::json::parse(StatusJson(status));
  ExpectEveryField(json, hanabi_sad::LearnerStatus::descriptor());
  EXPECT_EQ(json["updates"], "0");  // int64 as protobuf's JSON mapping writes it
  EXPECT_EQ(json["loss"], 0.0);
  EXPECT_EQ(json["last_evaluation"]["games"], 0);
}

TEST(StatusJsonTest, ReadsBackIntoTheSameMessage) {
  const hanabi_sad::LearnerStatus status = EveryFieldSet();
  const std::string json = StatusJson(status);
  ExpectEveryField(nlohmann::json::parse(json), hanabi_sad::LearnerStatus::descriptor());
  hanabi_sad::LearnerStatus parsed;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(json, &parsed).ok()) << json;
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(status, parsed)) << json;
}

TEST(StatusJsonTest, LeavesOutAnEvaluationNotYetFinished) {
  const nlohmann::json json = nlohmann::json::parse(StatusJson(hanabi_sad::LearnerStatus()));
  EXPECT_FALSE(json.contains("last_evaluation"));
  EXPECT_TRUE(json["actors"].empty());
  EXPECT_EQ(json["weights_version"], "0");
}

// One sample line: name, labels (name -> unescaped value) and the value.
struct Sample {
  std::string name;
  std::map<std::string, std::string> labels;
  std::string value;
};

struct Exposition {
  std::map<std::string, std::string> help;
  std::map<std::string, std::string> type;
  std::vector<Sample> samples;
};

bool IsPrometheusNumber(const std::string& text) {
  if (text == "NaN" || text == "+Inf" || text == "-Inf") return true;
  double value;
  return absl::SimpleAtod(text, &value) && std::isfinite(value);
}

// Parses the text format line by line, failing the test on any line that is not a HELP or TYPE
// comment or a `name{labels} value` sample, and on samples of a family that are not together
// after its TYPE line.
Exposition Parse(const std::string& text) {
  static const std::regex kHelp(R"(# HELP ([a-zA-Z_:][a-zA-Z0-9_:]*) (.*))");
  static const std::regex kType(R"(# TYPE ([a-zA-Z_:][a-zA-Z0-9_:]*) (counter|gauge))");
  static const std::regex kSample(
      R"(([a-zA-Z_:][a-zA-Z0-9_:]*)(\{(?:[a-zA-Z_][a-zA-Z0-9_]*="(?:[^"\\]|\\.)*",?)*\})? (\S+))");
  static const std::regex kLabel(R"re(([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)")re");
  Exposition exposition;
  EXPECT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n');
  std::string family;  // of the latest TYPE line
  std::set<std::string> finished;
  for (const absl::string_view line_view : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    const std::string line(line_view);
    std::smatch m;
    if (std::regex_match(line, m, kHelp)) {
      EXPECT_TRUE(exposition.help.emplace(m[1], m[2]).second) << "second HELP: " << line;
    } else if (std::regex_match(line, m, kType)) {
      EXPECT_TRUE(exposition.type.emplace(m[1], m[2]).second) << "second TYPE: " << line;
      EXPECT_TRUE(exposition.help.count(m[1])) << "TYPE before HELP: " << line;
      if (!family.empty()) finished.insert(family);
      family = m[1];
    } else if (std::regex_match(line, m, kSample)) {
      Sample sample{m[1], {}, m[3]};
      EXPECT_EQ(sample.name, family) << "sample outside its family: " << line;
      EXPECT_FALSE(finished.count(sample.name)) << "family split: " << line;
      EXPECT_TRUE(IsPrometheusNumber(sample.value)) << line;
      const std::string labels = m[2];
      for (std::sregex_iterator it(labels.begin(), labels.end(), kLabel), end; it != end; ++it) {
        std::string value;
        const std::string escaped = (*it)[2];
        for (size_t i = 0; i < escaped.size(); ++i) {
          if (escaped[i] != '\\') {
            value += escaped[i];
          } else {
            ++i;
            value += escaped[i] == 'n' ? '\n' : escaped[i];
          }
        }
        sample.labels[(*it)[1]] = value;
      }
      exposition.samples.push_back(std::move(sample));
    } else {
      ADD_FAILURE() << "not Prometheus text format: \"" << line << "\"";
    }
  }
  return exposition;
}

bool HasSample(const Exposition& exposition, const std::string& name,
               const std::string& label = "") {
  for (const Sample& s : exposition.samples) {
    if (s.name == name && (label.empty() || s.labels.count(label))) return true;
  }
  return false;
}

// The metric names the header promises; the only names not made from the field's are these.
std::string Segment(const FieldDescriptor* field) {
  static const auto* kRenamed = new std::map<std::string, std::string>{
      {"hanabi_sad.LearnerStatus.actors", "actor"},
      {"hanabi_sad.LearnerStatus.last_evaluation", "eval"},
      {"hanabi_sad.ActorSeen.seconds_ago", "last_seen_seconds"},
  };
  const auto it = kRenamed->find(field->full_name());
  return it == kRenamed->end() ? field->name() : it->second;
}

void ExpectEveryField(const Exposition& exposition, const Descriptor* descriptor,
                      const std::string& prefix, const std::string& element_metric) {
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const FieldDescriptor* f = descriptor->field(i);
    const std::string name = prefix + "_" + Segment(f);
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      ExpectEveryField(exposition, f->message_type(), name, f->is_repeated() ? name : "");
    } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_STRING && !element_metric.empty()) {
      bool labelled = false;  // a string of a list element labels that element's samples
      for (const Sample& s : exposition.samples) {
        labelled |= s.name.rfind(element_metric, 0) == 0 && s.labels.count(f->name());
      }
      EXPECT_TRUE(labelled) << f->full_name() << " labels no " << element_metric << "_* sample";
    } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_STRING) {
      EXPECT_TRUE(HasSample(exposition, name + "_info", f->name())) << f->full_name();
    } else {
      EXPECT_TRUE(HasSample(exposition, name)) << f->full_name() << ": no " << name;
      EXPECT_TRUE(exposition.type.count(name)) << name;
    }
  }
}

TEST(PrometheusTextTest, HasAMetricForEveryField) {
  const Exposition exposition = Parse(PrometheusText(EveryFieldSet()));
  ExpectEveryField(exposition, hanabi_sad::LearnerStatus::descriptor(), "hanabi_learner", "");
}

TEST(PrometheusTextTest, ParsesLineByLineWithTypesHelpAndLabels) {
  hanabi_sad::LearnerStatus status;
  status.set_updates(1234);
  status.set_updates_per_s(12.5);
  status.set_loss(std::nan(""));
  status.set_weights_version(-1);
  status.set_mean_q(1e-7);
  hanabi_sad::ActorSeen* a0 = status.add_actors();
  a0->set_actor_id("a0");
  a0->set_seconds_ago(1.5);
  status.add_actors()->set_actor_id("a1");
  hanabi_sad::Evaluation* eval = status.mutable_last_evaluation();
  eval->set_mean_score(21.25);
  eval->set_games(1000);
  for (int score = 0; score <= 25; ++score) eval->add_score_histogram(score == 25 ? 7 : 0);
  const std::string text = PrometheusText(status);
  const Exposition exposition = Parse(text);

  EXPECT_EQ(exposition.type.at("hanabi_learner_updates"), "counter");
  EXPECT_EQ(exposition.type.at("hanabi_learner_updates_per_s"), "gauge");
  EXPECT_EQ(exposition.type.at("hanabi_learner_eval_mean_score"), "gauge");
  EXPECT_FALSE(exposition.help.at("hanabi_learner_updates").empty());
  for (const char* line :
       {"hanabi_learner_updates 1234\n", "hanabi_learner_updates_per_s 12.5\n",
        "hanabi_learner_loss NaN\n", "hanabi_learner_weights_version -1\n",
        "hanabi_learner_mean_q 1e-07\n", "hanabi_learner_replay_size 0\n",
        "hanabi_learner_actor_last_seen_seconds{actor_id=\"a0\"} 1.5\n",
        "hanabi_learner_actor_last_seen_seconds{actor_id=\"a1\"} 0\n",
        "hanabi_learner_eval_mean_score 21.25\n", "hanabi_learner_eval_sem 0\n",
        "hanabi_learner_eval_perfect_rate 0\n", "hanabi_learner_eval_games 1000\n",
        "hanabi_learner_eval_at_update 0\n", "hanabi_learner_eval_score_histogram{score=\"0\"} 0\n",
        "hanabi_learner_eval_score_histogram{score=\"25\"} 7\n"}) {
    EXPECT_NE(text.find(line), std::string::npos) << "no line " << line << "in\n" << text;
  }
}

TEST(PrometheusTextTest, EscapesLabelValues) {
  hanabi_sad::LearnerStatus status;
  status.add_actors()->set_actor_id("host \"b\"\\3\nx");
  const std::string text = PrometheusText(status);
  EXPECT_NE(text.find(R"(hanabi_learner_actor_last_seen_seconds{actor_id="host \"b\"\\3\nx"} 0)"),
            std::string::npos)
      << text;
  const Exposition exposition = Parse(text);
  ASSERT_TRUE(HasSample(exposition, "hanabi_learner_actor_last_seen_seconds", "actor_id"));
  for (const Sample& s : exposition.samples) {
    if (s.name == "hanabi_learner_actor_last_seen_seconds") {
      EXPECT_EQ(s.labels.at("actor_id"), "host \"b\"\\3\nx");
    }
  }
}

TEST(PrometheusTextTest, HasNoEvaluationOrActorSamplesBeforeThereAreAny) {
  const Exposition exposition = Parse(PrometheusText(hanabi_sad::LearnerStatus()));
  EXPECT_TRUE(HasSample(exposition, "hanabi_learner_updates"));
  for (const Sample& s : exposition.samples) {
    EXPECT_EQ(s.name.rfind("hanabi_learner_eval_", 0), std::string::npos) << s.name;
    EXPECT_EQ(s.name.rfind("hanabi_learner_actor_", 0), std::string::npos) << s.name;
  }
}

}  // namespace
}  // namespace hanabi::learner
