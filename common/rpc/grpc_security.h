// Who may talk to the run's services, and over what: server TLS and bearer tokens, read from
// one secrets directory (deploy/make_certs.sh makes one):
//   ca.pem                    the CA clients verify the servers' certificates with
//   server.pem, server.key    the certificate (and key) the replay server and learner serve
//   actor.token               actors: insert episodes, lease slots, read weights and config
//   learner.token             the learner: sample and update priorities (nobody else may)
//   viewer.token              people and scrapers: status, metrics, the dashboard
// A process reads only the files its role needs, so an actor's copy may hold just ca.pem and
// actor.token. Without a directory there is neither TLS nor a token, which is allowed only on
// loopback addresses unless the process is started with --insecure.
#ifndef HANABI_SAD_COMMON_RPC_GRPC_SECURITY_H_
#define HANABI_SAD_COMMON_RPC_GRPC_SECURITY_H_

#include <functional>
#include <initializer_list>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "grpcpp/grpcpp.h"

namespace hanabi {

enum class Role { kActor, kLearner, kViewer };

// "actor", "learner", "viewer".
absl::string_view RoleName(Role role);

// True for literal loopback addresses only: an IPv4 address in 127.0.0.0/8 ("127.0.0.1:7100"),
// "[::1]:port", and unix sockets. A name, "localhost" included, is not: what it resolves to is
// up to the machine's resolver, and "127.example.com" is no loopback at all.
bool IsLoopbackAddress(absl::string_view address);

// Which roles may call each method of a service, by the method's full path
// ("/hanabi_sad.ReplayService/SampleEpisodes"). A method not listed (the health service) takes
// any accepted token.
using MethodRoles = std::map<std::string, std::vector<Role>, std::less<>>;

// The table of one service ("hanabi_sad.ReplayService", a generated Service's
// service_full_name()): each method's name with its roles.
MethodRoles RolesOfMethods(
    absl::string_view service,
    std::initializer_list<std::pair<const char*, std::vector<Role>>> methods);
// Every role.
inline const std::vector<Role> kAnyRole = {Role::kActor, Role::kLearner, Role::kViewer};

class Security {
 public:
  // No TLS, no tokens, refusing non-loopback addresses.
  Security() = default;

  // `secrets_dir` empty: off. NOT_FOUND when the directory does not exist. The files are read
  // by the calls below, each naming the file it lacks.
  static absl::StatusOr<Security> Create(const std::string& secrets_dir, bool insecure);

  bool enabled() const { return !dir_.empty(); }
  const std::string& dir() const { return dir_; }
  // The path of one of the directory's files.
  std::string File(absl::string_view name) const;

  // For a server about to listen on `address` for `what` (the flag or field that set it):
  // TLS with server.pem and server.key, having read the tokens of `roles` (it accepts those).
  // Every call's token is checked from its headers, before its request is read or parsed (an
  // AuthMetadataProcessor on the credentials): a call without an accepted token is refused
  // with UNAUTHENTICATED, and one whose token's role may not call the method (`methods`) with
  // PERMISSION_DENIED, having cost the server only its headers. The caller's role is then in
  // the call's AuthContext for CheckCaller.
  // FAILED_PRECONDITION when security is off and `address` is not loopback without --insecure;
  // NOT_FOUND / INVALID_ARGUMENT naming a missing or malformed file.
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentials(
      absl::string_view what, const std::string& address, std::initializer_list<Role> roles,
      MethodRoles methods = {});
  // The same check for a plain listener (the learner's HTTP endpoints, served over TLS by
  // cpp-httplib from the same files): OK or FAILED_PRECONDITION.
  absl::Status CheckListen(absl::string_view what, const std::string& address) const;
  // For a plain listener that no gRPC server shares (the play page): reads the tokens of
  // `roles`, which CheckCallerHeader then accepts (ServerCredentials does this for its own).
  // OK when security is off; NOT_FOUND / INVALID_ARGUMENT naming a missing or malformed file.
  absl::Status AcceptTokens(std::initializer_list<Role> roles);

  // Who calls, and whether it may: authentication (the call carries a token that
  // ServerCredentials' processor accepted) and authorization (that token's role is one of
  // `roles`). OK (always when off); UNAUTHENTICATED when the call carries no accepted token;
  // PERMISSION_DENIED naming the tokens it needs when it holds another role's.
  grpc::Status CheckCaller(const grpc::ServerContextBase& context,
                           absl::Span<const Role> roles) const;
  // The same with the roles `methods` gives `method` of `service` (which it must list).
  grpc::Status CheckCaller(const grpc::ServerContextBase& context, const MethodRoles& methods,
                           absl::string_view service, absl::string_view method) const;
  // The same for an HTTP Authorization header's value ("Bearer TOKEN"): OK (always when off),
  // UNAUTHENTICATED without an accepted token, PERMISSION_DENIED for another role's.
  absl::Status CheckCallerHeader(absl::string_view authorization,
                                 absl::Span<const Role> roles) const;

  // For a client acting as `as`: TLS verified against ca.pem with `as`'s token on every call;
  // plain when off. NOT_FOUND / INVALID_ARGUMENT naming a missing or malformed file.
  absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentials(Role as) const;

 private:
  absl::StatusOr<std::string> Read(absl::string_view name) const;
  absl::StatusOr<std::string> Token(Role role) const;

  std::string dir_;
  bool insecure_ = false;
  std::map<Role, std::string> accepted_;  // tokens a server accepts, by role
};

// "the actor or learner token".
std::string TokensNamed(absl::Span<const Role> roles);

// True for the refusals retrying cannot mend (UNAUTHENTICATED, PERMISSION_DENIED): a loop
// waiting for a service stops on them with the error.
bool IsPermanentRefusal(const grpc::Status& status);

// The arguments of every client channel: the run's message limit both ways, reconnect attempts
// 100 ms after a failure, then at least every second (gRPC's back-off starts at 1 s and grows
// to 2 minutes, so a client started before its server, or whose server restarted, waited that
// long after the server came back), and keepalive pings (kKeepalive):
// a server that vanished without closing (a partition, a machine gone) is noticed within
// kKeepalive + kKeepaliveTimeout and the calls on it fail UNAVAILABLE, instead of waiting on
// a half-open connection forever.
grpc::ChannelArguments ClientChannelArguments(int max_message_bytes);

// Keepalive on both sides of every connection: a ping after kKeepalive without traffic, the
// connection dropped when it is not answered within kKeepaliveTimeout.
inline constexpr int kKeepaliveMs = 10000;
inline constexpr int kKeepaliveTimeoutMs = 10000;

// The same for a server: pings to its clients on idle connections, and clients' pings allowed
// as often as ClientChannelArguments sends them.
void SetServerKeepalive(grpc::ServerBuilder& builder);

// A client channel to `address` with ClientChannelArguments and `security`'s credentials.
absl::StatusOr<std::shared_ptr<grpc::Channel>> OpenChannel(const std::string& address,
                                                           const Security& security, Role as,
                                                           int max_message_bytes);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_RPC_GRPC_SECURITY_H_
