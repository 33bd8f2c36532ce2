# Helpers that keep each directory's CMakeLists.txt a few lines long.

set(HANABI_WARNINGS -Wall -Wextra)

# Every include path is the source tree's root, so an include names the file's path
# ("common/hanabi/hanabi_game.h") and its folder is its library's include prefix. That root
# alone would let any file include any header; project_check_includes() (below) closes that:
# a file may include only the headers of its own target and of the libraries it links.

# add_project_library(name SOURCES ... [HEADERS ...] DEPS ...): a static library. It owns the
# header of each source (foo.cc: foo.h beside it) and the header-only files in HEADERS.
function(add_project_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;HEADERS;DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES} ${ARG_HEADERS})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${HANABI_WARNINGS})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
  project_register_target(${name} ${ARG_SOURCES} ${ARG_HEADERS})
endfunction()

# add_project_interface_library(name HEADERS ... DEPS ...): a header-only library.
function(add_project_interface_library name)
  cmake_parse_arguments(ARG "" "" "HEADERS;DEPS" ${ARGN})
  add_library(${name} INTERFACE)
  target_include_directories(${name} INTERFACE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} INTERFACE ${ARG_DEPS})
  project_register_target(${name} ${ARG_HEADERS})
endfunction()

# add_project_executable(name SOURCES ... DEPS ...)
function(add_project_executable name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${HANABI_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS})
  project_register_target(${name} ${ARG_SOURCES})
endfunction()

# add_project_test(name SOURCES ... DEPS ... LABELS ... [TIMEOUT s] [ARGS ...]): a GoogleTest
# binary registered with ctest under the given labels (unit, integration, slow; sanitize: also
# run under AddressSanitizer and UndefinedBehaviorSanitizer by deploy/sanitize.sh; fuzz).
# TIMEOUT defaults to 60 s: a unit test runs in seconds (under 10 s here, sanitizers included);
# a test that may take minutes says so with its own TIMEOUT, and is `integration` or `slow`.
function(add_project_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;DEPS;LABELS;ARGS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${HANABI_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  project_register_target(${name} ${ARG_SOURCES})
  add_test(NAME ${name} COMMAND ${name} ${ARG_ARGS})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 60)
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

# project_register_target(target FILES...): records `target` and the files it owns (FILES, and
# the header beside each .cc) for project_check_includes().
function(project_register_target target)
  set_property(GLOBAL APPEND PROPERTY HANABI_PROJECT_TARGETS ${target})
  # Its folder: the first component of the directory that defines it (replay_server/storage:
  # replay_server), for project_check_folders().
  file(RELATIVE_PATH dir "${PROJECT_SOURCE_DIR}" "${CMAKE_CURRENT_SOURCE_DIR}")
  string(REGEX REPLACE "/.*" "" folder "${dir}")
  set_property(GLOBAL PROPERTY HANABI_FOLDER_OF_${target} "${folder}")
  foreach(file IN LISTS ARGN)
    get_filename_component(path "${file}" ABSOLUTE BASE_DIR "${CMAKE_CURRENT_SOURCE_DIR}")
    file(RELATIVE_PATH path "${PROJECT_SOURCE_DIR}" "${path}")
    set(owned "${path}")
    string(REGEX REPLACE "\\.cc$" ".h" header "${path}")
    if(NOT header STREQUAL path AND EXISTS "${PROJECT_SOURCE_DIR}/${header}")
      list(APPEND owned "${header}")
    endif()
    foreach(owned_path IN LISTS owned)
      set_property(GLOBAL APPEND PROPERTY HANABI_FILES_OF_${target} "${owned_path}")
      if(owned_path MATCHES "\\.h$")
        get_property(owner GLOBAL PROPERTY "HANABI_OWNER_OF_${owned_path}")
        if(owner AND NOT owner STREQUAL target)
          message(FATAL_ERROR "${owned_path} belongs to both ${owner} and ${target}")
        endif()
        set_property(GLOBAL PROPERTY "HANABI_OWNER_OF_${owned_path}" ${target})
      endif()
    endforeach()
  endforeach()
endfunction()

# project_check_includes(): the configure step fails when a file of a project target includes
# a project header ("dir/foo.h") that belongs to no library, or to one the target does not
# link, directly or through others. proto/*.pb.h belong to hanabi_proto. Run once, after every
# directory is added.
function(project_check_includes)
  get_property(targets GLOBAL PROPERTY HANABI_PROJECT_TARGETS)
  set(problems "")
  foreach(target IN LISTS targets)
    project_link_closure(${target} closure)
    get_property(files GLOBAL PROPERTY HANABI_FILES_OF_${target})
    foreach(file IN LISTS files)
      file(STRINGS "${PROJECT_SOURCE_DIR}/${file}" includes REGEX "^#include \"[^\"]+\"")
      foreach(line IN LISTS includes)
        string(REGEX REPLACE "^#include \"([^\"]+)\".*" "\\1" header "${line}")
        if(header MATCHES "^proto/.*\\.pb\\.h$")
          set(owner hanabi_proto)
        elseif(EXISTS "${PROJECT_SOURCE_DIR}/${header}")
          get_property(owner GLOBAL PROPERTY "HANABI_OWNER_OF_${header}")
        else()
          continue()  # not ours (a system or third-party header)
        endif()
        if(NOT owner)
          list(APPEND problems "${file} includes ${header}, which no library owns")
        elseif(NOT owner IN_LIST closure)
          list(APPEND problems "${file} (${target}) includes ${header} of ${owner}, which ${target} does not link")
        endif()
      endforeach()
    endforeach()
  endforeach()
  if(problems)
    list(JOIN problems "\n  " text)
    message(FATAL_ERROR "Includes across library boundaries:\n  ${text}")
  endif()
endfunction()

# project_check_folders(SERVICES folder... BENCH folder): the configure step fails when
#   - a target of one service's folder links a library of another service's folder, directly or
#     through others (the replay server's folder must not need the actor's sender; a test of one
#     service against another's library lives in tests/);
#   - an executable of the bench folder is more than its one *_main.cc: a bench is a thin main
#     over libraries, and what it shares is a library of the bench folder;
#   - a target outside the bench folder links a library of it.
# Run once, after every directory is added.
function(project_check_folders)
  cmake_parse_arguments(ARG "" "BENCH" "SERVICES" ${ARGN})
  get_property(targets GLOBAL PROPERTY HANABI_PROJECT_TARGETS)
  set(problems "")
  foreach(target IN LISTS targets)
    get_property(folder GLOBAL PROPERTY HANABI_FOLDER_OF_${target})
    get_target_property(type ${target} TYPE)
    if(folder STREQUAL ARG_BENCH AND type STREQUAL "EXECUTABLE")
      get_target_property(sources ${target} SOURCES)
      list(LENGTH sources count)
      if(NOT count EQUAL 1 OR NOT sources MATCHES "_main\\.cc$")
        list(APPEND problems "${target} (${folder}/) is not one *_main.cc: ${sources}")
      endif()
    endif()
    project_link_closure(${target} closure)
    foreach(linked IN LISTS closure)
      get_property(linked_folder GLOBAL PROPERTY HANABI_FOLDER_OF_${linked})
      if(linked STREQUAL target OR NOT linked_folder OR linked_folder STREQUAL folder)
        continue()
      endif()
      if(folder IN_LIST ARG_SERVICES AND linked_folder IN_LIST ARG_SERVICES)
        list(APPEND problems
             "${target} (${folder}/) links ${linked} of another service's folder, ${linked_folder}/")
      elseif(linked_folder STREQUAL ARG_BENCH)
        list(APPEND problems "${target} (${folder}/) links ${linked}, a library of ${ARG_BENCH}/")
      endif()
    endforeach()
  endforeach()
  if(problems)
    list(JOIN problems "\n  " text)
    message(FATAL_ERROR "Links across folder boundaries:\n  ${text}")
  endif()
endfunction()
