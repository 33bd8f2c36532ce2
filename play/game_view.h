// The game as the person at the table may see it, as the play page's JSON (the view
// play/play_server.h documents): partners' cards, what the hints told about every card, the
// table, the moves in words with the agent's top three Q values, the person's legal moves.
// Never the person's own cards.
#ifndef HANABI_SAD_PLAY_GAME_VIEW_H_
#define HANABI_SAD_PLAY_GAME_VIEW_H_

#include <string>

#include "play/play_game.h"

namespace hanabi::play {

// Where a finished (or abandoned) game was saved.
struct SavedFiles {
  std::string hanab_live;
  std::string game;
  std::string episode;
};

// `saved`: null until the game is saved.
std::string GameViewJson(const PlayGame& game, const std::string& game_id, const SavedFiles* saved);

}  // namespace hanabi::play

#endif  // HANABI_SAD_PLAY_GAME_VIEW_H_
