# FOGCAL_GIT_COMMIT: the commit the source tree is at, captured when CMake configures, for the
# files fogcal writes (docs/coefficient-file.md). "unknown" when the tree is not a git checkout
# (a source tarball) or git is missing. A "-dirty" suffix is not added: the commit names what was
# checked out; uncommitted changes are the builder's business.
#
# CMake re-runs the configuration when HEAD or the branch it points at moves, so the value
# follows new commits; only the one generated source (build_info.cpp) is recompiled.
set(FOGCAL_GIT_COMMIT "unknown")
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --verify HEAD
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                  OUTPUT_VARIABLE _commit OUTPUT_STRIP_TRAILING_WHITESPACE
                  RESULT_VARIABLE _rc ERROR_QUIET)
  if(_rc EQUAL 0 AND _commit MATCHES "^[0-9a-f]+$")
    set(FOGCAL_GIT_COMMIT "${_commit}")
    foreach(_ref HEAD packed-refs)
      execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --git-path ${_ref}
                      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                      OUTPUT_VARIABLE _path OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
      list(APPEND _watch ${_path})
    endforeach()
    execute_process(COMMAND ${GIT_EXECUTABLE} symbolic-ref -q HEAD
                    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                    OUTPUT_VARIABLE _branch OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    if(_branch)
      execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --git-path ${_branch}
                      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                      OUTPUT_VARIABLE _path OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
      list(APPEND _watch ${_path})
    endif()
    foreach(_file ${_watch})
      if(NOT IS_ABSOLUTE "${_file}")
        set(_file "${PROJECT_SOURCE_DIR}/${_file}")
      endif()
      if(EXISTS "${_file}")
        set_property(DIRECTORY ${PROJECT_SOURCE_DIR} APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${_file}")
      endif()
    endforeach()
  endif()
endif()
message(STATUS "fogcal git commit: ${FOGCAL_GIT_COMMIT}")
