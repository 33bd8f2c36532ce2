#include "tests/extreme_values.h"

#include <cstdint>
#include <limits>

#include "absl/strings/str_cat.h"

namespace hanabi::test_support {

namespace {

using google::protobuf::FieldDescriptor;

template <typename T>
std::vector<std::string> IntegerValues() {
  std::vector<std::string> values = {absl::StrCat(std::numeric_limits<T>::max()), "0", "1", "2"};
  if (std::numeric_limits<T>::is_signed) {
    values.push_back(absl::StrCat(std::numeric_limits<T>::min()));
    values.push_back("-1");
  }
  return values;
}

std::vector<std::string> FloatingValues() {
  return {"nan", "inf", "-inf", "1e308", "-1e308", "1e38", "1e-308", "-1", "0", "1"};
}

}  // namespace

std::vector<ExtremeValue> ExtremeValues(const google::protobuf::Descriptor& message,
                                        const std::string& prefix) {
  std::vector<ExtremeValue> out;
  for (int i = 0; i < message.field_count(); ++i) {
    const FieldDescriptor& f = *message.field(i);
    const std::string path = prefix.empty() ? f.name() : absl::StrCat(prefix, ".", f.name());
    if (f.is_repeated()) continue;
    std::vector<std::string> values;
    switch (f.cpp_type()) {
      case FieldDescriptor::CPPTYPE_MESSAGE:
        for (ExtremeValue& v : ExtremeValues(*f.message_type(), path)) out.push_back(std::move(v));
        continue;
      case FieldDescriptor::CPPTYPE_INT32:
        values = IntegerValues<int32_t>();
        break;
      case FieldDescriptor::CPPTYPE_INT64:
        values = IntegerValues<int64_t>();
        break;
      case FieldDescriptor::CPPTYPE_UINT32:
        values = IntegerValues<uint32_t>();
        break;
      case FieldDescriptor::CPPTYPE_UINT64:
        values = IntegerValues<uint64_t>();
        break;
      case FieldDescriptor::CPPTYPE_DOUBLE:
      case FieldDescriptor::CPPTYPE_FLOAT:
        values = FloatingValues();
        break;
      default:
        continue;
    }
    for (const std::string& v : values) out.push_back({path, absl::StrCat(path, "=", v)});
  }
  return out;
}

}  // namespace hanabi::test_support
