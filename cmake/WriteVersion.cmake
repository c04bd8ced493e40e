# cmake -DSOURCE_DIR=... -DOUTPUT=... -DVERSION=... -P WriteVersion.cmake: writes the version
# source (cmake/BraccioVersion.cmake) with the source tree's git commit, "-modified" after it if
# tracked files differ from it, or "unknown" outside a git checkout; touches OUTPUT only when its
# text changes.
set(commit unknown)
find_program(GIT git)
if(GIT)
  execute_process(COMMAND ${GIT} -C ${SOURCE_DIR} rev-parse --short=12 HEAD
                  OUTPUT_VARIABLE head OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE failed
                  ERROR_QUIET)
  if(NOT failed AND head)
    set(commit ${head})
    execute_process(COMMAND ${GIT} -C ${SOURCE_DIR} diff --quiet HEAD --
                    RESULT_VARIABLE modified ERROR_QUIET)
    if(modified)
      string(APPEND commit "-modified")
    endif()
  endif()
endif()
file(WRITE ${OUTPUT}.new
"// Generated at build time by cmake/WriteVersion.cmake.
#include \"braccio/common/version.hpp\"

namespace braccio::version {

const char* number() { return \"${VERSION}\"; }
const char* commit() { return \"${commit}\"; }

}  // namespace braccio::version
")
file(COPY_FILE ${OUTPUT}.new ${OUTPUT} ONLY_IF_DIFFERENT)
file(REMOVE ${OUTPUT}.new)
