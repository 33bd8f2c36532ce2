#include "common/model/torch_error.h"
#include "common/model/state_dict_file.h"

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <map>
#include <memory>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/types/span.h"
#include "caffe2/serialize/inline_container.h"
#include "common/base/status_macros.h"

namespace hanabi {
namespace {

// What the unpickler's stack holds.
struct Value;
using ValuePtr = std::shared_ptr<Value>;
struct Value {
  enum Kind {
    kNone,
    kBool,
    kInt,
    kFloat,
    kString,
    kTuple,
    kList,
    kDict,
    kGlobal,
    kStorage,
    kTensor
  };
  Kind kind = kNone;
  int64_t i = 0;
  double f = 0;
  std::string s;                                    // string; global "module.name"; storage key
  std::vector<ValuePtr> items;                      // tuple, list; tensor: its rebuild arguments
  std::vector<std::pair<ValuePtr, ValuePtr>> dict;  // in insertion order
  std::string storage_type;                         // storage: "FloatStorage", ...
};

ValuePtr Make(Value::Kind kind) {
  auto v = std::make_shared<Value>();
  v->kind = kind;
  return v;
}

absl::Status Bad(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("data.pkl: ", what));
}

// The globals a state dict of tensors refers to; anything else is refused.
bool AllowedGlobal(const std::string& name) {
  return name == "collections.OrderedDict" || name == "torch._utils._rebuild_tensor_v2" ||
         (absl::StartsWith(name, "torch.") && absl::EndsWith(name, "Storage") &&
          name.find('.', 6) == std::string::npos);
}

class Unpickler {
 public:
  Unpickler(const char* data, size_t size) : begin_(data), p_(data), end_(data + size) {}

  absl::StatusOr<ValuePtr> Run() {
    while (true) {
      if (p_ >= end_) return Bad("ends before its STOP opcode");
      const uint8_t op = static_cast<uint8_t>(*p_++);
      switch (op) {
        case 0x80:  // PROTO
          RETURN_IF_ERROR(Skip(1));
          break;
        case 0x95:  // FRAME (protocol 4)
          RETURN_IF_ERROR(Skip(8));
          break;
        case '.':  // STOP
          if (stack_.size() != 1) return Bad("does not end with exactly one object");
          return stack_.back();
        case '(':
          marks_.push_back(stack_.size());
          break;
        case 'N':
          stack_.push_back(Make(Value::kNone));
          break;
        case 0x88:
        case 0x89: {  // NEWTRUE, NEWFALSE
          auto v = Make(Value::kBool);
          v->i = op == 0x88;
          stack_.push_back(v);
          break;
        }
        case 'K':
        case 'M':
        case 'J': {  // BININT1, BININT2, BININT
          const int n = op == 'K' ? 1 : op == 'M' ? 2 : 4;
          ASSIGN_OR_RETURN(const uint64_t u, ReadLittle(n));
          auto v = Make(Value::kInt);
          v->i = n == 4 ? static_cast<int32_t>(u) : static_cast<int64_t>(u);
          stack_.push_back(v);
          break;
        }
        case 0x8a: {  // LONG1
          ASSIGN_OR_RETURN(const uint64_t n, ReadLittle(1));
          if (n > 8) return Bad("an integer longer than 8 bytes");
          ASSIGN_OR_RETURN(uint64_t u, ReadLittle(static_cast<int>(n)));
          if (n > 0 && n < 8 && (u >> (8 * n - 1)) & 1) u |= ~uint64_t{0} << (8 * n);  // sign
          auto v = Make(Value::kInt);
          v->i = static_cast<int64_t>(u);
          stack_.push_back(v);
          break;
        }
        case 'G': {  // BINFLOAT, big-endian
          if (end_ - p_ < 8) return Bad("truncated float");
          uint64_t u = 0;
          for (int k = 0; k < 8; ++k) u = (u << 8) | static_cast<uint8_t>(p_[k]);
          p_ += 8;
          auto v = Make(Value::kFloat);
          std::memcpy(&v->f, &u, sizeof(v->f));
          stack_.push_back(v);
          break;
        }
        case 'X':
        case 0x8c:
        case 'T':
        case 'U': {  // BINUNICODE, SHORT_BINUNICODE, BINSTRING, SHORT_BINSTRING
          ASSIGN_OR_RETURN(const uint64_t n, ReadLittle(op == 'X' || op == 'T' ? 4 : 1));
          if (static_cast<uint64_t>(end_ - p_) < n) return Bad("truncated string");
          auto v = Make(Value::kString);
          v->s.assign(p_, n);
          p_ += n;
          stack_.push_back(v);
          break;
        }
        case 'c': {  // GLOBAL module\nname\n
          ASSIGN_OR_RETURN(std::string module, ReadLine());
          ASSIGN_OR_RETURN(std::string name, ReadLine());
          auto v = Make(Value::kGlobal);
          v->s = absl::StrCat(module, ".", name);
          if (!AllowedGlobal(v->s)) {
            return Bad(
                absl::StrCat("refers to ", v->s, ", which a state dict of tensors does not"));
          }
          stack_.push_back(v);
          break;
        }
        case ')':
          stack_.push_back(Make(Value::kTuple));
          break;
        case 0x85:
        case 0x86:
        case 0x87: {  // TUPLE1..3
          const size_t n = op - 0x84;
          if (stack_.size() < n) return Bad("a tuple of more items than the stack holds");
          auto v = Make(Value::kTuple);
          v->items.assign(stack_.end() - n, stack_.end());
          stack_.resize(stack_.size() - n);
          stack_.push_back(v);
          break;
        }
        case 't': {  // TUPLE
          ASSIGN_OR_RETURN(auto items, PopMark());
          auto v = Make(Value::kTuple);
          v->items = std::move(items);
          stack_.push_back(v);
          break;
        }
        case ']':
          stack_.push_back(Make(Value::kList));
          break;
        case '}':
          stack_.push_back(Make(Value::kDict));
          break;
        case 'a':
        case 'e': {  // APPEND, APPENDS
          std::vector<ValuePtr> items;
          if (op == 'e') {
            ASSIGN_OR_RETURN(items, PopMark());
          } else {
            ASSIGN_OR_RETURN(auto item, Pop());
            items.push_back(item);
          }
          if (stack_.empty() || stack_.back()->kind != Value::kList)
            return Bad("APPEND to a non-list");
          for (auto& item : items) stack_.back()->items.push_back(item);
          break;
        }
        case 's':
        case 'u': {  // SETITEM, SETITEMS
          std::vector<ValuePtr> items;
          if (op == 'u') {
            ASSIGN_OR_RETURN(items, PopMark());
          } else {
            if (stack_.size() < 2) return Bad("SETITEM without a key and a value");
            items.assign(stack_.end() - 2, stack_.end());
            stack_.resize(stack_.size() - 2);
          }
          if (items.size() % 2 != 0) return Bad("SETITEMS with a key but no value");
          if (stack_.empty() || stack_.back()->kind != Value::kDict)
            return Bad("SETITEM on a non-dict");
          for (size_t k = 0; k < items.size(); k += 2) {
            stack_.back()->dict.emplace_back(items[k], items[k + 1]);
          }
          break;
        }
        case 'q':
        case 'r': {  // BINPUT, LONG_BINPUT
          ASSIGN_OR_RETURN(const uint64_t index, ReadLittle(op == 'q' ? 1 : 4));
          if (stack_.empty()) return Bad("BINPUT on an empty stack");
          memo_[index] = stack_.back();
          break;
        }
        case 0x94:  // MEMOIZE (protocol 4)
          if (stack_.empty()) return Bad("MEMOIZE on an empty stack");
          memo_[memo_.size()] = stack_.back();
          break;
        case 'h':
        case 'j': {  // BINGET, LONG_BINGET
          ASSIGN_OR_RETURN(const uint64_t index, ReadLittle(op == 'h' ? 1 : 4));
          auto it = memo_.find(index);
          if (it == memo_.end())
            return Bad(absl::StrCat("BINGET of memo entry ", index, ", never put"));
          stack_.push_back(it->second);
          break;
        }
        case 'Q': {  // BINPERSID: ('storage', <type>, key, location, numel)
          ASSIGN_OR_RETURN(auto pid, Pop());
          if (pid->kind != Value::kTuple || pid->items.size() != 5 ||
              pid->items[0]->kind != Value::kString || pid->items[0]->s != "storage" ||
              pid->items[1]->kind != Value::kGlobal || pid->items[2]->kind != Value::kString) {
            return Bad("a persistent id that is not a tensor storage");
          }
          auto v = Make(Value::kStorage);
          v->s = pid->items[2]->s;
          v->storage_type = pid->items[1]->s.substr(6);  // after "torch."
          stack_.push_back(v);
          break;
        }
        case 'R': {  // REDUCE
          ASSIGN_OR_RETURN(auto args, Pop());
          ASSIGN_OR_RETURN(auto callable, Pop());
          if (callable->kind != Value::kGlobal || args->kind != Value::kTuple) {
            return Bad("REDUCE of something other than a global and its arguments");
          }
          if (callable->s == "collections.OrderedDict") {
            if (!args->items.empty()) return Bad("an OrderedDict built from arguments");
            stack_.push_back(Make(Value::kDict));
          } else if (callable->s == "torch._utils._rebuild_tensor_v2") {
            auto v = Make(Value::kTensor);
            v->items = args->items;
            stack_.push_back(v);
          } else {
            return Bad(absl::StrCat("calls ", callable->s, ", which a state dict does not"));
          }
          break;
        }
        case 'b': {  // BUILD: a state dict's _metadata attribute, not needed here
          ASSIGN_OR_RETURN(auto state, Pop());
          if (stack_.empty() || stack_.back()->kind != Value::kDict) {
            return Bad("BUILD of something other than the state dict");
          }
          break;
        }
        default:
          return Bad(absl::StrCat("opcode 0x", absl::Hex(op), " at byte ", p_ - 1 - begin_,
                                  ", which torch.save does not write for a state dict"));
      }
    }
  }

 private:
  absl::Status Skip(size_t n) {
    if (static_cast<size_t>(end_ - p_) < n) return Bad("truncated");
    p_ += n;
    return absl::OkStatus();
  }
  absl::StatusOr<uint64_t> ReadLittle(int n) {
    if (end_ - p_ < n) return Bad("truncated");
    uint64_t u = 0;
    for (int k = n - 1; k >= 0; --k) u = (u << 8) | static_cast<uint8_t>(p_[k]);
    p_ += n;
    return u;
  }
  absl::StatusOr<std::string> ReadLine() {
    const char* nl = static_cast<const char*>(std::memchr(p_, '\n', end_ - p_));
    if (nl == nullptr) return Bad("truncated GLOBAL");
    std::string line(p_, nl);
    p_ = nl + 1;
    return line;
  }
  absl::StatusOr<ValuePtr> Pop() {
    if (stack_.empty() || (!marks_.empty() && marks_.back() == stack_.size())) {
      return Bad("pops an empty stack");
    }
    ValuePtr v = stack_.back();
    stack_.pop_back();
    return v;
  }
  absl::StatusOr<std::vector<ValuePtr>> PopMark() {
    if (marks_.empty()) return Bad("a MARK-ed opcode without a MARK");
    const size_t mark = marks_.back();
    marks_.pop_back();
    std::vector<ValuePtr> items(stack_.begin() + mark, stack_.end());
    stack_.resize(mark);
    return items;
  }

  const char* const begin_;
  const char* p_;
  const char* const end_;
  std::vector<ValuePtr> stack_;
  std::vector<size_t> marks_;
  std::map<uint64_t, ValuePtr> memo_;
};

absl::StatusOr<std::vector<int64_t>> IntTuple(const ValuePtr& v, absl::string_view what) {
  if (v->kind != Value::kTuple) return Bad(absl::StrCat("a tensor's ", what, " is not a tuple"));
  std::vector<int64_t> out;
  for (const auto& item : v->items) {
    if (item->kind != Value::kInt || item->i < 0) {
      return Bad(absl::StrCat("a tensor's ", what, " is not a tuple of non-negative integers"));
    }
    out.push_back(item->i);
  }
  return out;
}

// One tensor of the dict: its storage record, viewed as _rebuild_tensor_v2's arguments say.
absl::StatusOr<torch::Tensor> RebuildTensor(caffe2::serialize::PyTorchStreamReader& reader,
                                            const std::string& name, const Value& v) {
  // (storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])
  if (v.items.size() < 6 || v.items[0]->kind != Value::kStorage ||
      v.items[1]->kind != Value::kInt) {
    return Bad(absl::StrCat("tensor '", name, "' is not built as torch.save builds one"));
  }
  const Value& storage = *v.items[0];
  if (storage.storage_type != "FloatStorage") {
    return absl::InvalidArgumentError(absl::StrCat("tensor '", name, "' is of ",
                                                   storage.storage_type,
                                                   "; only float32 (FloatStorage) is read"));
  }
  ASSIGN_OR_RETURN(auto sizes, IntTuple(v.items[2], "size"));
  ASSIGN_OR_RETURN(auto strides, IntTuple(v.items[3], "stride"));
  if (sizes.size() != strides.size()) {
    return Bad(absl::StrCat("tensor '", name, "' has ", sizes.size(), " sizes and ", strides.size(),
                            " strides"));
  }
  const std::string record = "data/" + storage.s;
  if (!reader.hasRecord(record)) {
    return absl::InvalidArgumentError(
        absl::StrCat("tensor '", name, "' refers to record ", record, ", which the file lacks"));
  }
  auto [data, bytes] = reader.getRecord(record);
  const int64_t available = static_cast<int64_t>(bytes / sizeof(float));
  const int64_t offset = v.items[1]->i;
  int64_t last = offset;  // the largest element index the view reaches
  bool empty = false;
  for (size_t d = 0; d < sizes.size(); ++d) {
    if (sizes[d] == 0) empty = true;
    last += (sizes[d] - 1) * strides[d];
  }
  if (!empty && (offset < 0 || last >= available)) {
    return absl::InvalidArgumentError(absl::StrCat("tensor '", name, "' reaches element ", last,
                                                   " of record ", record, ", which holds ",
                                                   available, " floats"));
  }
  torch::Tensor flat = torch::empty({available});
  if (bytes > 0) std::memcpy(flat.data_ptr<float>(), data.get(), available * sizeof(float));
  return flat.as_strided(sizes, strides, offset).contiguous();
}

// Pickle writing: each value as Python's pickler would write it at protocol 2, without memo
// entries (a pickle needs none; Python's unpickler takes it as it is).
class Pickler {
 public:
  void Proto() { out_ += "\x80\x02"; }
  void Global(absl::string_view module, absl::string_view name) {
    absl::StrAppend(&out_, "c", module, "\n", name, "\n");
  }
  void String(absl::string_view s) {
    out_ += 'X';
    Little(s.size(), 4);
    out_.append(s.data(), s.size());
  }
  void Int(int64_t v) {  // |v| < 2^31 here
    out_ += 'J';
    Little(static_cast<uint32_t>(static_cast<int32_t>(v)), 4);
  }
  void IntTuple(absl::Span<const int64_t> v) {
    if (v.empty()) {
      out_ += ')';
      return;
    }
    out_ += '(';
    for (int64_t x : v) Int(x);
    out_ += 't';
  }
  void EmptyOrderedDict() {
    Global("collections", "OrderedDict");
    out_ += ")R";
  }
  void Op(char op) { out_ += op; }
  std::string& bytes() { return out_; }

 private:
  void Little(uint64_t v, int n) {
    for (int k = 0; k < n; ++k) out_ += static_cast<char>((v >> (8 * k)) & 0xff);
  }
  std::string out_;
};

}  // namespace

absl::StatusOr<StateDict> ReadStateDict(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat("no state-dict file ", path));
  }
  try {
    caffe2::serialize::PyTorchStreamReader reader(path);
    if (!reader.hasRecord("data.pkl")) {
      return absl::InvalidArgumentError(
          absl::StrCat(path,
                       " is a zip archive without data.pkl: not a torch.save file (a TorchScript "
                       "module has code/ and constants.pkl; save its state_dict() instead)"));
    }
    auto [pickle, size] = reader.getRecord("data.pkl");
    Unpickler unpickler(static_cast<const char*>(pickle.get()), size);
    absl::StatusOr<ValuePtr> root = unpickler.Run();
    if (!root.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": ", root.status().message()));
    }
    if ((*root)->kind != Value::kDict) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, " holds no state dict (its pickle is not a dict of tensors)"));
    }
    StateDict result;
    for (const auto& [key, value] : (*root)->dict) {
      if (key->kind != Value::kString || value->kind != Value::kTensor) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": its dict holds an entry that is not a named tensor (after ",
                         result.empty() ? std::string("none") : result.back().first, ")"));
      }
      absl::StatusOr<torch::Tensor> tensor = RebuildTensor(reader, key->s, *value);
      if (!tensor.ok()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": ", tensor.status().message()));
      }
      result.emplace_back(key->s, *std::move(tensor));
    }
    return result;
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path,
                     " is not a zip-format torch.save file (PyTorch >= 1.6; an older file must be "
                     "re-saved with a newer PyTorch): ",
                     TorchErrorMessage(e)));
  }
}

absl::Status WriteStateDict(const std::string& path, const StateDict& tensors,
                            const std::vector<std::string>& module_prefixes) {
  Pickler p;
  p.Proto();
  p.EmptyOrderedDict();
  std::vector<torch::Tensor> storages;
  if (!tensors.empty()) {
    p.Op('(');
    for (const auto& [name, tensor] : tensors) {
      if (tensor.scalar_type() != torch::kFloat32) {
        return absl::InvalidArgumentError(
            absl::StrCat("tensor '", name, "' is not float32: only float32 is written"));
      }
      if (tensor.numel() >= (int64_t{1} << 31)) {
        return absl::InvalidArgumentError(absl::StrCat("tensor '", name, "' is too large"));
      }
      const torch::Tensor t = tensor.detach().to(torch::kCPU).contiguous();
      const std::string key = std::to_string(storages.size());
      storages.push_back(t);
      p.String(name);
      p.Global("torch._utils", "_rebuild_tensor_v2");
      p.Op('(');
      p.Op('(');  // the persistent id
      p.String("storage");
      p.Global("torch", "FloatStorage");
      p.String(key);
      p.String("cpu");
      p.Int(t.numel());
      p.Op('t');
      p.Op('Q');
      p.Int(0);  // storage offset
      p.IntTuple(t.sizes());
      p.IntTuple(t.strides());
      p.Op('\x89');          // requires_grad False
      p.EmptyOrderedDict();  // backward hooks
      p.Op('t');
      p.Op('R');
    }
    p.Op('u');
  }
  // The state: {'_metadata': OrderedDict(prefix -> {'version': 1})}, set by BUILD.
  p.Op('}');
  p.String("_metadata");
  p.EmptyOrderedDict();
  p.Op('(');
  std::vector<std::string> prefixes = {""};
  prefixes.insert(prefixes.end(), module_prefixes.begin(), module_prefixes.end());
  for (const std::string& prefix : prefixes) {
    p.String(prefix);
    p.Op('}');
    p.String("version");
    p.Int(1);
    p.Op('s');
  }
  p.Op('u');
  p.Op('s');
  p.Op('b');
  p.Op('.');

  // The archive's folder is named after the file (PyTorchStreamWriter takes it from the file
  // name), so the temporary file is the final name inside a temporary directory.
  const std::filesystem::path target(path);
  const std::filesystem::path dir =
      (target.has_parent_path() ? target.parent_path() : std::filesystem::path(".")) /
      absl::StrCat(".", target.filename().string(), ".tmp-", getpid());
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec)
    return absl::UnavailableError(absl::StrCat("cannot create ", dir.string(), ": ", ec.message()));
  const std::filesystem::path tmp = dir / target.filename();
  try {
    caffe2::serialize::PyTorchStreamWriter writer(tmp.string());
    writer.writeRecord("data.pkl", p.bytes().data(), p.bytes().size());
    for (size_t k = 0; k < storages.size(); ++k) {
      writer.writeRecord(absl::StrCat("data/", k), storages[k].data_ptr<float>(),
                         storages[k].numel() * sizeof(float));
    }
    writer.writeEndOfFile();
  } catch (const std::exception& e) {
    std::filesystem::remove_all(dir, ec);
    return absl::UnavailableError(
        absl::StrCat("cannot write ", path, ": ", TorchErrorMessage(e)));
  }
  std::filesystem::rename(tmp, target, ec);
  std::error_code ignored;
  std::filesystem::remove_all(dir, ignored);
  if (ec) return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", ec.message()));
  return absl::OkStatus();
}

}  // namespace hanabi
