# Helpers that keep each directory's CMakeLists.txt a few lines long.

set(HANABI_WARNINGS -Wall -Wextra)

# add_project_library(name SOURCES ... DEPS ...): a static library rooted at the source tree,
# so includes read "common/foo.h".
function(add_project_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${HANABI_WARNINGS})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
endfunction()

# add_project_executable(name SOURCES ... DEPS ...)
function(add_project_executable name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${HANABI_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS})
endfunction()

# add_project_test(name SOURCES ... DEPS ... LABELS ... [TIMEOUT s] [ARGS ...]): a GoogleTest
# binary registered with ctest under the given labels (unit, integration, slow; sanitize: also
# run under AddressSanitizer and UndefinedBehaviorSanitizer by deploy/sanitize.sh; fuzz).
function(add_project_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;DEPS;LABELS;ARGS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${HANABI_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  add_test(NAME ${name} COMMAND ${name} ${ARG_ARGS})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABELS}" TIMEOUT ${ARG_TIMEOUT})
endfunction()

# The libraries `target` links, directly or through others (its LINK_LIBRARIES and every
# INTERFACE_LINK_LIBRARIES below them; generator expressions other than $<LINK_ONLY:...>
# are skipped), into `out`.
function(project_link_closure target out)
  set(seen "")
  set(todo "${target}")
  while(todo)
    list(POP_FRONT todo current)
    if(NOT TARGET "${current}" OR "${current}" IN_LIST seen)
      continue()
    endif()
    list(APPEND seen "${current}")
    get_target_property(type "${current}" TYPE)
    set(links "")
    if(NOT type STREQUAL "INTERFACE_LIBRARY")
      get_target_property(direct "${current}" LINK_LIBRARIES)
      if(direct)
        list(APPEND links ${direct})
      endif()
    endif()
    get_target_property(interface "${current}" INTERFACE_LINK_LIBRARIES)
    if(interface)
      list(APPEND links ${interface})
    endif()
    foreach(link IN LISTS links)
      string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" link "${link}")
      if(NOT link MATCHES "^\\$<")
        list(APPEND todo "${link}")
      endif()
    endforeach()
  endwhile()
  set(${out} "${seen}" PARENT_SCOPE)
endfunction()

# project_forbid_links(target FORBIDDEN...): the configure step fails when `target` links any
# of FORBIDDEN, directly or through other libraries. Keeps the boundaries the folders draw
# (the engine Abseil-only, the learner apart from the replay server) from wearing away.
function(project_forbid_links target)
  project_link_closure("${target}" closure)
  foreach(forbidden IN LISTS ARGN)
    if("${forbidden}" IN_LIST closure)
      message(FATAL_ERROR "${target} must not link ${forbidden}, but reaches it through its link "
                          "libraries (see the boundaries at the end of the top CMakeLists.txt)")
    endif()
  endforeach()
endfunction()
