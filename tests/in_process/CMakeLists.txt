# One service against another's real library in one process, over in-process gRPC channels
# (label unit): the actor against a real learner service and replay server, the episode sender
# against a real replay server. Here, not beside the actor's code, so that no service's folder
# links another service's library (the boundaries at the end of the top CMakeLists.txt).

add_project_test(actor_test
  SOURCES actor_test.cc
  DEPS hanabi_actor hanabi_learner hanabi_replay_service hanabi_wire hanabi_test_support
       hanabi_simulated_actor
  LABELS unit)

# EpisodeSenderTcpTest needs loopback TCP (a server restarted on its port, requests buffered by
# the transport), so it runs as a test of its own, labelled integration.
add_project_test(episode_sender_test
  SOURCES episode_sender_test.cc
  DEPS hanabi_episode_sender hanabi_replay_service hanabi_wire hanabi_test_support
  LABELS unit
  ARGS --gtest_filter=-EpisodeSenderTcpTest.*)
add_test(NAME episode_sender_tcp_test
         COMMAND episode_sender_test --gtest_filter=EpisodeSenderTcpTest.*)
set_tests_properties(episode_sender_tcp_test PROPERTIES LABELS integration TIMEOUT 60)
