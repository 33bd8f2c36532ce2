#include "common/http/page_token.h"

#include <string>

namespace hanabi {
namespace {

constexpr char kScript[] = R"js("use strict";
// The page's token (common/http/page_token.h): from the address's fragment, then the tab's
// sessionStorage.
const PAGE_TOKEN = (() => {
  const key = "hanabi-sad-token";
  const fromAddress = new URLSearchParams(location.hash.slice(1)).get("token");
  if (fromAddress) {
    sessionStorage.setItem(key, fromAddress);
    history.replaceState(null, "", location.pathname + location.search);
  }
  return sessionStorage.getItem(key);
})();
const AUTH_HEADERS = PAGE_TOKEN ? {"Authorization": "Bearer " + PAGE_TOKEN} : {};
)js";

}  // namespace

HttpRoute PageTokenRoute() {
  return {HttpRoute::Method::kGet, kPageTokenPath, /*open=*/true, [](const HttpRequest&) {
            return HttpResponse{200, "text/javascript", std::string(kScript), {}};
          }};
}

}  // namespace hanabi
