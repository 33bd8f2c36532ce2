#include "play/play_server.h"

#include <filesystem>
#include <optional>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/base/status_macros.h"
#include "common/base/tokens.h"
#include "common/http/page_token.h"
#include "learner/evaluate_tool.h"
#include "nlohmann/json.hpp"
#include "play/play_page.h"
#include "spdlog/spdlog.h"

namespace hanabi::play {
namespace {

using Json = nlohmann::json;

constexpr char kEndpoints[] =
    "the play server serves GET / (the page), GET /api/game, POST /api/move and POST /api/new";
constexpr char kCurrentFile[] = "current.json";

HttpResponse JsonResponse(int status, std::string body) {
  return {status, "application/json", std::move(body), {}};
}

HttpResponse Refusal(int status, absl::string_view message) {
  return JsonResponse(status, Json{{"error", std::string(message)}}.dump());
}

// The body as a JSON object; nullopt (and `error` set) when it is not one.
std::optional<Json> ParseObject(const std::string& body, std::string* error) {
  Json json = Json::parse(body, nullptr, /*allow_exceptions=*/false);
  if (json.is_discarded() || !json.is_object()) {
    *error = "the request body must be one JSON object";
    return std::nullopt;
  }
  return json;
}

// The integer field `name` of `json`; nullopt (and `error` set) when it is missing or not one.
std::optional<int64_t> IntField(const Json& json, const char* name, std::string* error) {
  auto it = json.find(name);
  if (it == json.end() || !it->is_number_integer()) {
    *error = absl::StrCat("\"", name, "\" must be an integer");
    return std::nullopt;
  }
  return it->get<int64_t>();
}

uint32_t RandomSeed() { return static_cast<uint32_t>(RandomIncarnation() % 1000000000u) + 1; }

}  // namespace

absl::Status PlayServerOptions::Validate() const {
  if (address.empty()) return absl::InvalidArgumentError("--http_address is empty");
  if (games_dir.empty()) return absl::InvalidArgumentError("--games_dir is empty");
  return game.Validate();
}

absl::StatusOr<std::unique_ptr<PlayServer>> PlayServer::Create(PlayServerOptions options) {
  RETURN_IF_ERROR(options.Validate());
  std::error_code ec;
  std::filesystem::create_directories(options.games_dir, ec);
  if (ec) {
    return absl::InternalError(
        absl::StrCat("cannot make the games directory ", options.games_dir, ": ", ec.message()));
  }
  std::unique_ptr<PlayServer> server(new PlayServer(std::move(options)));
  RETURN_IF_ERROR(server->StartFirstGame());
  const PlayServerOptions& o = server->options_;
  HttpServerOptions http;
  http.name = "play server";
  http.address = o.address;
  http.security = o.security;
  http.endpoints = kEndpoints;
  http.token_hint = "the page: open /#token=VIEWER_TOKEN";
  http.max_payload_bytes = kMaxPayloadBytes;
  PlayServer* self = server.get();
  using Method = HttpRoute::Method;
  http.routes = {
      PageTokenRoute(),
      {Method::kGet, "/", /*open=*/true,
       [](const HttpRequest&) -> HttpResponse {
         return {200, "text/html; charset=utf-8", std::string(PlayPage()), {}};
       }},
      {Method::kGet, "/api/game", /*open=*/false,
       [self](const HttpRequest&) { return self->GameView(); }},
      {Method::kPost, "/api/move", /*open=*/false,
       [self](const HttpRequest& request) { return self->Move(request.body); }},
      {Method::kPost, "/api/new", /*open=*/false,
       [self](const HttpRequest& request) { return self->NewGame(request.body); }},
  };
  ASSIGN_OR_RETURN(server->http_, HttpServer::Create(std::move(http)));
  return server;
}

absl::Status PlayServer::StartFirstGame() {
  absl::MutexLock lock(&mu_);
  const std::string current = absl::StrCat(options_.games_dir, "/", kCurrentFile);
  if (std::filesystem::exists(current)) {
    absl::StatusOr<PlayRecord> record = PlayRecord::Read(current);
    absl::StatusOr<std::unique_ptr<PlayGame>> game =
        record.ok() ? PlayGame::Resume(options_.game, *record)
                    : absl::StatusOr<std::unique_ptr<PlayGame>>(record.status());
    if (game.ok()) {
      game_ = *std::move(game);
      last_seed_ = record->seed;
      game_id_ = !record->game_id.empty() ? record->game_id : UniqueGameId(record->seed);
      spdlog::info("resumed the game in progress ({}, seed {}, turn {})", game_id_, record->seed,
                   game_->env().StepCount());
      return Persist();
    }
    std::error_code ec;
    std::filesystem::rename(current, current + ".unresumed", ec);
    spdlog::warn("cannot resume the game in {} ({}); kept as {}.unresumed, dealing a new game",
                 current, std::string(game.status().message()), current);
  }
  const uint32_t first = options_.game.seed != 0 ? options_.game.seed : RandomSeed();
  return Deal(first);
}

absl::Status PlayServer::Deal(uint32_t seed) {
  PlayGameOptions options = options_.game;
  options.seed = seed;
  ASSIGN_OR_RETURN(std::unique_ptr<PlayGame> game, PlayGame::Create(std::move(options)));
  game_ = std::move(game);
  saved_.reset();
  last_seed_ = seed;
  game_id_ = UniqueGameId(seed);
  spdlog::info("dealt {} (seed {}); the person sits in seat {}", game_id_, seed,
               options_.game.human_seat);
  return Persist();
}

std::string PlayServer::UniqueGameId(uint32_t seed) const {
  const std::string base =
      absl::StrCat("game-", absl::FormatTime("%Y%m%d-%H%M%S", absl::Now(), absl::LocalTimeZone()),
                   "-seed", seed);
  // Two games of one seed dealt within a second must not share files.
  std::string id = base;
  for (int n = 2; std::filesystem::exists(absl::StrCat(options_.games_dir, "/", id, ".game.json"));
       ++n) {
    id = absl::StrCat(base, "-", n);
  }
  return id;
}

uint32_t PlayServer::NextSeed() { return options_.game.seed != 0 ? last_seed_ + 1 : RandomSeed(); }

absl::Status PlayServer::Persist() {
  if (game_->finished()) return Save();
  return learner::WriteTextFile(absl::StrCat(options_.games_dir, "/", kCurrentFile),
                                Record().ToJson());
}

absl::Status PlayServer::Save() {
  if (saved_ != nullptr) return absl::OkStatus();
  const std::string stem = absl::StrCat(options_.games_dir, "/", game_id_);
  SavedFiles saved{stem + ".hanab-live.json", stem + ".game.json", stem + ".episode.pb"};
  if (absl::StatusOr<std::string> hanab_live = game_->HanabLiveJson(); hanab_live.ok()) {
    RETURN_IF_ERROR(learner::WriteTextFile(saved.hanab_live, *hanab_live + "\n"));
  } else if (absl::IsInvalidArgument(hanab_live.status())) {
    saved.hanab_live.clear();  // a game hanab.live cannot show
  } else {
    return hanab_live.status();
  }
  RETURN_IF_ERROR(learner::WriteTextFile(saved.game, Record().ToJson() + "\n"));
  RETURN_IF_ERROR(learner::WriteTextFile(saved.episode, game_->Episode().SerializeAsString()));
  std::error_code ec;
  std::filesystem::remove(absl::StrCat(options_.games_dir, "/", kCurrentFile), ec);
  spdlog::info("{} {} at turn {} with score {}: saved as {}.*", game_id_,
               game_->finished() ? "ended" : "abandoned", game_->env().StepCount(),
               game_->env().Score(), stem);
  saved_ = std::make_unique<SavedFiles>(std::move(saved));
  return absl::OkStatus();
}

PlayRecord PlayServer::Record() const {
  PlayRecord record = game_->Record();
  record.game_id = game_id_;
  return record;
}

HttpResponse PlayServer::ViewLocked() {
  return JsonResponse(200, GameViewJson(*game_, game_id_, saved_.get()));
}

HttpResponse PlayServer::GameView() {
  absl::MutexLock lock(&mu_);
  return ViewLocked();
}

HttpResponse PlayServer::Move(const std::string& body) {
  std::string error;
  std::optional<Json> json = ParseObject(body, &error);
  std::optional<int64_t> turn, uid;
  if (json) turn = IntField(*json, "turn", &error);
  if (turn) uid = IntField(*json, "uid", &error);
  if (!uid) return Refusal(400, absl::StrCat(error, ": send {\"turn\": T, \"uid\": U}"));
  absl::MutexLock lock(&mu_);
  const int now = game_->env().StepCount();
  if (*turn != now) {
    return Refusal(
        409, absl::StrCat("The game has moved on (another tab?): it is at turn ", now,
                          ", this page showed turn ", *turn, "; it now shows the game as it is"));
  }
  if (*uid < 0 || *uid > 1000) return Refusal(400, absl::StrCat("move ", *uid, " is no move"));
  if (absl::Status s = game_->HumanMove(static_cast<int>(*uid)); !s.ok()) {
    // HumanMove leaves the game unchanged on a refused move; a failure after the person's move
    // was made (the network) is the server's.
    if (absl::IsInvalidArgument(s)) return Refusal(400, s.message());
    spdlog::error("{}: {}", game_id_, std::string(s.message()));
    return Refusal(500, s.message());
  }
  if (absl::Status s = Persist(); !s.ok()) {
    spdlog::error("{}: {}", game_id_, std::string(s.message()));
    return Refusal(500, s.message());
  }
  return ViewLocked();
}

HttpResponse PlayServer::NewGame(const std::string& body) {
  std::string error;
  std::optional<Json> json = ParseObject(body.empty() ? "{}" : body, &error);
  if (!json) return Refusal(400, error);
  std::optional<int64_t> seed;
  if (json->contains("seed")) {
    seed = IntField(*json, "seed", &error);
    if (!seed || *seed < 1 || *seed > 0xffffffffLL) {
      return Refusal(400, "\"seed\" must be an integer from 1 to 4294967295");
    }
  }
  absl::MutexLock lock(&mu_);
  // The game being left is kept, unless nobody moved in it yet.
  if (!game_->finished() && !game_->moves().empty()) {
    if (absl::Status s = Save(); !s.ok()) return Refusal(500, s.message());
  }
  if (absl::Status s = Deal(seed ? static_cast<uint32_t>(*seed) : NextSeed()); !s.ok()) {
    return Refusal(500, s.message());
  }
  return ViewLocked();
}

}  // namespace hanabi::play
