# Writes OUT, the definition of ms::build_commit(): the commit of the tree being built
# (12 hex digits, "+" when tracked files differ from it; "unknown" outside a git
# checkout). Run at every build; the file is rewritten only when that text changes, so an
# unchanged tree rebuilds nothing.
execute_process(COMMAND git -C "${SOURCE_DIR}" rev-parse --short=12 HEAD
                OUTPUT_VARIABLE commit OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE failed ERROR_QUIET)
if(failed OR commit STREQUAL "")
  set(commit "unknown")
else()
  execute_process(COMMAND git -C "${SOURCE_DIR}" diff --quiet HEAD -- RESULT_VARIABLE changed ERROR_QUIET)
  if(changed)
    string(APPEND commit "+")
  endif()
endif()
set(text "// Generated at build time by cmake/build_commit.cmake.\n#include \"src/util/build_commit.h\"\n\nnamespace ms {\nconst char* build_commit() { return \"${commit}\"; }\n}  // namespace ms\n")
if(EXISTS "${OUT}")
  file(READ "${OUT}" previous)
endif()
if(NOT previous STREQUAL text)
  file(WRITE "${OUT}" "${text}")
endif()
