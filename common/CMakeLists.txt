# The libraries the three services share, one per folder, each depending only on those above
# it in this list (checked at the end of the top CMakeLists.txt):
#   base/    hanabi_base    status_macros.h: RETURN_IF_ERROR, ASSIGN_OR_RETURN (Abseil only)
#   files/   hanabi_files   files that survive a crash: the file layer a test can crash,
#                           CRC-32s, checksummed files written atomically (Abseil, zlib)
#   hanabi/  hanabi_engine  the game engine: HLE-exact Hanabi and the matrix game (Abseil only)
#   export/  hanabi_export  played games as hanab.live JSON replays (the engine, nlohmann_json)
#   rpc/     hanabi_rpc     the gRPC toolkit: TLS and tokens, channels, Status both ways, waits,
#                           port files and shutdown signals (gRPC, no protos of ours)
#   http/    hanabi_http    the HTTP(S) server of the pages: routes, TLS, bearer tokens (httplib)
#   wire/    hanabi_wire    the run config, the episode format, its recorder and its validation
#                           (the engine, the protos; no LibTorch)
#   model/   hanabi_model   the network, its weights on the wire, priorities, games stepped by
#                           one policy, greedy evaluation (LibTorch, the wire, the toolkit)
add_subdirectory(base)
add_subdirectory(files)
add_subdirectory(hanabi)
add_subdirectory(export)
add_subdirectory(rpc)
add_subdirectory(http)
add_subdirectory(wire)
add_subdirectory(model)
