# The play page in headless Chromium (play_browser_test.py): whole games clicked on the page of
# the real play tool, with the reference's small trained agent (shared/reference/sad_agents,
# imported once), over HTTP, and over HTTPS with the viewer token. Needs chromium,
# chromium-driver and python3-selenium (deploy/setup.sh installs them); 10-20 s each here.
add_test(NAME play_agent_import
         COMMAND import_reference "${HANABI_SHARED_DIR}/reference/sad_agents/trained_128x1.pthw"
                 "${CMAKE_CURRENT_BINARY_DIR}/trained_128x1.pt")
set_tests_properties(play_agent_import PROPERTIES
  LABELS integration TIMEOUT 60 FIXTURES_SETUP play_agent)

add_test(NAME play_browser_test
         COMMAND /usr/bin/python3 "${CMAKE_CURRENT_SOURCE_DIR}/play_browser_test.py"
                 --play $<TARGET_FILE:play> --checkpoint "${CMAKE_CURRENT_BINARY_DIR}/trained_128x1.pt"
                 --games 3)
add_test(NAME play_browser_tls_test
         COMMAND /usr/bin/python3 "${CMAKE_CURRENT_SOURCE_DIR}/play_browser_test.py"
                 --play $<TARGET_FILE:play> --checkpoint "${CMAKE_CURRENT_BINARY_DIR}/trained_128x1.pt"
                 --games 1 --secrets --policy_seed 2)
set_tests_properties(play_browser_test play_browser_tls_test PROPERTIES
  LABELS integration TIMEOUT 60 FIXTURES_REQUIRED play_agent)
