// The learner's dashboard: one HTML page, served at GET / (learner/status_http.h), that draws
// the run's curves with dygraphs from GET /history (every metrics.jsonl record, so a resumed run
// shows its whole history) and shows the live GET /status. It polls both every 5 seconds and
// needs nothing from outside the learner: the charting library comes from the learner too
// (/dygraph.min.js, Debian's libjs-dygraphs).
//
// For tests and scripts, each chart's element (id "chart-<name>", class "chart") carries
// data-points, the number of points it has drawn, and data-drawn="true" once it has drawn;
// the page's element "error" holds the latest failure, empty when all is well.
#ifndef HANABI_SAD_LEARNER_DASHBOARD_PAGE_H_
#define HANABI_SAD_LEARNER_DASHBOARD_PAGE_H_

#include "absl/strings/string_view.h"

namespace hanabi::learner {

// The page's HTML (static; any thread).
absl::string_view DashboardPage();

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_DASHBOARD_PAGE_H_
