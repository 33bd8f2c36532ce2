#include "common/rpc/grpc_security.h"

#include <arpa/inet.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/base/status_macros.h"
#include "common/base/tokens.h"
#include "common/rpc/host_port.h"

namespace hanabi {
namespace {

constexpr absl::string_view kBearer = "Bearer ";
// Shorter tokens are refused: make_certs.sh writes 43 characters (256 random bits).
constexpr size_t kMinTokenLength = 16;

std::string TokenFile(Role role) { return absl::StrCat(RoleName(role), ".token"); }

// The AuthContext property in which the processor leaves a call's role.
constexpr char kRoleProperty[] = "hanabi-role";

// The role whose token `authorization` ("Bearer TOKEN") is, if any. Every accepted token is
// compared (SameSecret), whichever matches, so how long a refusal takes says nothing.
const Role* RoleOf(absl::string_view authorization, const std::map<Role, std::string>& tokens) {
  if (!absl::ConsumePrefix(&authorization, kBearer)) return nullptr;
  const Role* found = nullptr;
  for (const auto& [role, token] : tokens) {
    if (SameSecret(authorization, token)) found = &role;
  }
  return found;
}

// Checks each call's token from its headers, before gRPC reads the request: a refused call
// costs the server its headers only, however large the message it was about to send.
class TokenProcessor final : public grpc::AuthMetadataProcessor {
 public:
  TokenProcessor(std::map<Role, std::string> tokens, MethodRoles methods)
      : tokens_(std::move(tokens)), methods_(std::move(methods)) {}

  // A map lookup and a few comparisons: no need for a thread of its own.
  bool IsBlocking() const override { return false; }

  grpc::Status Process(const InputMetadata& metadata, grpc::AuthContext* context,
                       OutputMetadata* consumed, OutputMetadata*) override {
    const auto authorization = metadata.find("authorization");
    if (authorization == metadata.end()) {
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          "no token: this server needs 'authorization: Bearer TOKEN'");
    }
    const absl::string_view value(authorization->second.data(), authorization->second.size());
    const Role* role = RoleOf(value, tokens_);
    if (role == nullptr) {
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          "wrong token: it is none of the tokens this server accepts");
    }
    if (const auto path = metadata.find(":path"); path != metadata.end()) {
      const auto method =
          methods_.find(absl::string_view(path->second.data(), path->second.size()));
      if (method != methods_.end() &&
          std::find(method->second.begin(), method->second.end(), *role) == method->second.end()) {
        std::string needed;
        for (Role r : method->second) {
          absl::StrAppend(&needed, needed.empty() ? "" : " or ", RoleName(r));
        }
        return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                            absl::StrCat("this call (", method->first, ") needs the ", needed,
                                         " token, not the ", RoleName(*role), " token"));
      }
    }
    context->AddProperty(kRoleProperty, std::string(RoleName(*role)));
    // The handlers need the role only; the token goes no further.
    consumed->insert({"authorization", std::string(value)});
    return grpc::Status::OK;
  }

 private:
  const std::map<Role, std::string> tokens_;
  const MethodRoles methods_;
};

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
  const absl::StatusOr<HostPort> parsed = ParseHostPort(address);
  if (!parsed.ok()) return false;
  // Literal addresses only (inet_pton takes no names and no shorthand like "127.1").
  in6_addr v6;
  if (inet_pton(AF_INET6, parsed->host.c_str(), &v6) == 1) return IN6_IS_ADDR_LOOPBACK(&v6);
  in_addr v4;
  return inet_pton(AF_INET, parsed->host.c_str(), &v4) == 1 && (ntohl(v4.s_addr) >> 24) == 127;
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

absl::Status Security::AcceptTokens(std::initializer_list<Role> roles) {
  if (!enabled()) return absl::OkStatus();
  for (Role role : roles) {
    ASSIGN_OR_RETURN(auto token, Token(role));
    accepted_[role] = token;
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Security::ServerCredentials(
    absl::string_view what, const std::string& address, std::initializer_list<Role> roles,
    MethodRoles methods) {
  RETURN_IF_ERROR(CheckListen(what, address));
  if (!enabled()) return grpc::InsecureServerCredentials();
  RETURN_IF_ERROR(AcceptTokens(roles));
  ASSIGN_OR_RETURN(auto cert, Read("server.pem"));
  ASSIGN_OR_RETURN(auto key, Read("server.key"));
  grpc::SslServerCredentialsOptions options(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  options.pem_key_cert_pairs.push_back({key, cert});
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::SslServerCredentials(options);
  credentials->SetAuthMetadataProcessor(
      std::make_shared<TokenProcessor>(accepted_, std::move(methods)));
  return credentials;
}

MethodRoles RolesOfMethods(
    absl::string_view service,
    std::initializer_list<std::pair<const char*, std::vector<Role>>> methods) {
  MethodRoles table;
  for (const auto& [method, roles] : methods)
    table[absl::StrCat("/", service, "/", method)] = roles;
  return table;
}

grpc::Status Security::CheckCaller(const grpc::ServerContextBase& context,
                                   const MethodRoles& methods, absl::string_view service,
                                   absl::string_view method) const {
  const auto it = methods.find(absl::StrCat("/", service, "/", method));
  if (it == methods.end()) {  // a handler that forgot its table's entry: refuse, never allow
    return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                        absl::StrCat("no roles are known for ", service, "/", method));
  }
  return CheckCaller(context, it->second);
}

std::string TokensNamed(absl::Span<const Role> roles) {
  std::string names;
  for (Role role : roles) absl::StrAppend(&names, names.empty() ? "" : " or ", RoleName(role));
  return absl::StrCat("the ", names, " token");
}

grpc::Status Security::CheckCaller(const grpc::ServerContextBase& context,
                                   absl::Span<const Role> roles) const {
  if (!enabled()) return grpc::Status::OK;
  const std::shared_ptr<const grpc::AuthContext> auth = context.auth_context();
  const std::vector<grpc::string_ref> held =
      auth == nullptr ? std::vector<grpc::string_ref>() : auth->FindPropertyValues(kRoleProperty);
  if (held.empty()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        "no token: this server needs 'authorization: Bearer TOKEN'");
  }
  const absl::string_view role(held.back().data(), held.back().size());
  for (Role r : roles) {
    if (role == RoleName(r)) return grpc::Status::OK;
  }
  return grpc::Status(
      grpc::StatusCode::PERMISSION_DENIED,
      absl::StrCat("this call needs ", TokensNamed(roles), ", not the ", role, " token"));
}

absl::Status Security::CheckCallerHeader(absl::string_view authorization,
                                         absl::Span<const Role> roles) const {
  if (!enabled()) return absl::OkStatus();
  const Role* role = RoleOf(authorization, accepted_);
  if (role == nullptr) {
    return absl::UnauthenticatedError(authorization.empty() ? "no token" : "wrong token");
  }
  if (std::find(roles.begin(), roles.end(), *role) == roles.end()) {
    return absl::PermissionDeniedError(
        absl::StrCat("this needs ", TokensNamed(roles), ", not the ", RoleName(*role), " token"));
  }
  return absl::OkStatus();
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
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, kKeepaliveMs);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, kKeepaliveTimeoutMs);
  // Also on a connection with no call open (an actor between weight polls), and without a
  // limit on pings between data frames (a stream can be idle longer than a ping period).
  args.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  return args;
}

void SetServerKeepalive(grpc::ServerBuilder& builder) {
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, kKeepaliveMs);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, kKeepaliveTimeoutMs);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  // Clients ping every kKeepaliveMs; a server refuses (GOAWAY, "too many pings") clients that
  // ping more often than this, so it must allow at least that rate.
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                             kKeepaliveMs / 2);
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
