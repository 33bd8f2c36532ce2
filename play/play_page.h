// The play page: one HTML document, served at GET / (play/play_server.h), on which a person
// plays Hanabi in a browser with the agents in the other seats. It holds no game data: it
// fetches GET /api/game on load and after every refusal, and POSTs /api/move and /api/new,
// drawing each view the server answers (no polling). It needs nothing from outside the
// server (no CDN, fonts or images). A server with a token: the page takes it from the address's
// fragment (/#token=T) with /page_token.js (common/http/page_token.h), as the learner's
// dashboard does.
//
// The page's DOM, for tests and scripts:
//   body                  data-turn, data-finished ("true"/"false"), data-your-turn
//                         ("true"/"false") and data-game-id of the view drawn last, and
//                         data-rendered, a count of views drawn (a test waits for it to change)
//   #message              the latest refusal or failure (the "error" of a 400 or 409, a network
//                         error), empty when none; cleared when the person's next click is sent
//   #status               whose turn it is, or that the game is over
//   #seed, #score, #clues, #lives, #deck, #turn    each just the number
//   #fireworks            a .firework[data-color=L] per colour L, its text holding the count
//   #discards             a .card per discarded card
//   #hand-P               seat P's hand: .card elements in slot order (oldest first), each with
//                         data-card (the face, "G2", or "" for the person's own cards, whose text
//                         never holds a face), data-hint-color (a letter) and data-hint-rank (a
//                         number), "" when no hint revealed it
//   #moves                a .move per move made (data-turn, data-player), newest first; an
//                         agent's holds a .q per Q value shown (its top three)
//   #last-agent-move      the latest agent move with its .q items, larger
//   #legal                a button.move-button (data-uid, data-kind: play/discard/hint) per
//                         legal move of the person, grouped by kind; empty when not their turn
//   #new-game             POSTs /api/new with {} (or {"seed": S} when #new-seed holds S). Once
//                         the game is over (or before its first move) one click deals; mid-game
//                         the first click arms it (data-armed="true", for 5 s) and the second
//                         abandons the game and deals
//   #saved                when the game is over, the paths of the files it was saved to
//   #end                  when the game is over, the final score and how the game ended
#ifndef HANABI_SAD_PLAY_PLAY_PAGE_H_
#define HANABI_SAD_PLAY_PLAY_PAGE_H_

#include "absl/strings/string_view.h"

namespace hanabi::play {

// The page's HTML (static; any thread).
absl::string_view PlayPage();

}  // namespace hanabi::play

#endif  // HANABI_SAD_PLAY_PLAY_PAGE_H_
