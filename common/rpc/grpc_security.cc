#include "common/rpc/grpc_security.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/base/status_macros.h"
#include "common/base/tokens.h"

namespace hanabi {
namespace {

constexpr absl::string_view kBearer = "Bearer ";
// Shorter tokens are refused: make_certs.sh writes 43 characters (256 random bits).
constexpr size_t kMinTokenLength = 16;

std::string TokenFile(Role role) { return absl::StrCat(RoleName(role), ".token"); }

}  // namespace

absl::string_view RoleName(Role role) {
  switch (role) {
    case Role::kActor:
      return "actor";
    case Role::kLearner:
      return "learner";
    case Role::kViewer:
      return "viewer";
  }
  return "unknown";
}

bool IsLoopbackAddress(absl::string_view address) {
  if (absl::StartsWith(address, "unix:")) return true;
  absl::string_view host = address;
  if (absl::ConsumePrefix(&host, "[")) {
    const size_t end = host.find(']');
    if (end == absl::string_view::npos) return false;
    host = host.substr(0, end);
    return host == "::1";
  }
  const size_t colon = host.rfind(':');
  if (colon != absl::string_view::npos) host = host.substr(0, colon);
  if (absl::AsciiStrToLower(host) == "localhost") return true;
  return absl::StartsWith(host, "127.");
}

absl::StatusOr<Security> Security::Create(const std::string& secrets_dir, bool insecure) {
  Security security;
  security.insecure_ = insecure;
  if (secrets_dir.empty()) return security;
  std::error_code ec;
  if (!std::filesystem::is_directory(secrets_dir, ec)) {
    return absl::NotFoundError(absl::StrCat("--secrets ", secrets_dir,
                                            " is not a directory (deploy/make_certs.sh DIR "
                                            "makes one)"));
  }
  security.dir_ = secrets_dir;
  return security;
}

std::string Security::File(absl::string_view name) const {
  return (std::filesystem::path(dir_) / std::string(name)).string();
}

absl::StatusOr<std::string> Security::Read(absl::string_view name) const {
  const std::string path = File(name);
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat("cannot read ", path, " (the secrets directory lacks ", name, ")"));
  }
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

absl::StatusOr<std::string> Security::Token(Role role) const {
  ASSIGN_OR_RETURN(auto text, Read(TokenFile(role)));
  const std::string token(absl::StripAsciiWhitespace(text));
  if (token.size() < kMinTokenLength || token.find_first_of(" \t\r\n") != std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(File(TokenFile(role)),
                                                   " must hold one token of ", kMinTokenLength,
                                                   " or more characters without spaces"));
  }
  return token;
}

absl::Status Security::CheckListen(absl::string_view what, const std::string& address) const {
  if (enabled() || insecure_ || IsLoopbackAddress(address)) return absl::OkStatus();
  return absl::FailedPreconditionError(
      absl::StrCat(what, " is ", address,
                   ", which is not loopback, and there is no TLS and no token: give --secrets DIR "
                   "(deploy/make_certs.sh DIR makes one) or, on a network you trust, --insecure"));
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Security::ServerCredentials(
    absl::string_view what, const std::string& address, std::initializer_list<Role> roles) {
  RETURN_IF_ERROR(CheckListen(what, address));
  if (!enabled()) return grpc::InsecureServerCredentials();
  for (Role role : roles) {
    ASSIGN_OR_RETURN(auto token, Token(role));
    accepted_[role] = token;
  }
  ASSIGN_OR_RETURN(auto cert, Read("server.pem"));
  ASSIGN_OR_RETURN(auto key, Read("server.key"));
  grpc::SslServerCredentialsOptions options(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  options.pem_key_cert_pairs.push_back({key, cert});
  return grpc::SslServerCredentials(options);
}

grpc::Status Security::Authorize(const grpc::ServerContext& context,
                                 std::initializer_list<Role> roles) const {
  if (!enabled()) return grpc::Status::OK;
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        "no token: this server needs 'authorization: Bearer TOKEN'");
  }
  absl::string_view value(it->second.data(), it->second.size());
  if (absl::ConsumePrefix(&value, kBearer)) {
    for (Role role : roles) {
      const auto token = accepted_.find(role);
      if (token != accepted_.end() && SameSecret(value, token->second)) return grpc::Status::OK;
    }
  }
  std::string allowed;
  for (Role role : roles) absl::StrAppend(&allowed, allowed.empty() ? "" : " or ", RoleName(role));
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                      absl::StrCat("wrong token: this call needs the ", allowed, " token"));
}

bool Security::AuthorizeHeader(absl::string_view authorization) const {
  if (!enabled()) return true;
  if (!absl::ConsumePrefix(&authorization, kBearer)) return false;
  bool ok = false;
  for (const auto& [role, token] : accepted_) ok |= SameSecret(authorization, token);
  return ok;
}

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> Security::ChannelCredentials(
    Role as) const {
  if (!enabled()) return grpc::InsecureChannelCredentials();
  ASSIGN_OR_RETURN(auto ca, Read("ca.pem"));
  ASSIGN_OR_RETURN(auto token, Token(as));
  grpc::SslCredentialsOptions options;
  options.pem_root_certs = ca;
  return grpc::CompositeChannelCredentials(grpc::SslCredentials(options),
                                           grpc::AccessTokenCredentials(token));
}

grpc::ChannelArguments ClientChannelArguments(int max_message_bytes) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(max_message_bytes);
  args.SetMaxSendMessageSize(max_message_bytes);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 5000);
  return args;
}

bool IsPermanentRefusal(const grpc::Status& status) {
  return status.error_code() == grpc::StatusCode::UNAUTHENTICATED ||
         status.error_code() == grpc::StatusCode::PERMISSION_DENIED;
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> OpenChannel(const std::string& address,
                                                           const Security& security, Role as,
                                                           int max_message_bytes) {
  ASSIGN_OR_RETURN(auto credentials, security.ChannelCredentials(as));
  return grpc::CreateCustomChannel(address, credentials, ClientChannelArguments(max_message_bytes));
}

}  // namespace hanabi
