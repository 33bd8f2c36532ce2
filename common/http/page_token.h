// The bearer token of the project's pages (the learner's dashboard, the play page) when their
// server wants one (--secrets): one script, served by each of those servers at
// kPageTokenPath, that both pages load before their own.
//
// The page is opened at its address with the token in the fragment (https://HOST:PORT/#token=T),
// which browsers never send to the server or put in its logs. The script takes the token out of
// the address at once (so it is not left in the history, a bookmark, a shared link or a
// screenshot) and keeps it in the tab's sessionStorage for reloads. It defines PAGE_TOKEN (the
// token, or null) and AUTH_HEADERS (the headers a fetch of the server's data sends: an
// Authorization header with the token, or none).
#ifndef HANABI_SAD_COMMON_HTTP_PAGE_TOKEN_H_
#define HANABI_SAD_COMMON_HTTP_PAGE_TOKEN_H_

#include "common/http/http_server.h"

namespace hanabi {

inline constexpr char kPageTokenPath[] = "/page_token.js";

// GET kPageTokenPath: the script, open (it holds no data).
HttpRoute PageTokenRoute();

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HTTP_PAGE_TOKEN_H_
