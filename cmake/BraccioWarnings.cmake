# braccio_warnings(<target>): the warning set every host target builds with.
function(braccio_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wconversion
    -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual
    -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough)
  # The same set on clang (the sanitize preset): its -Wconversion also warns of sign changes,
  # which g++ leaves to -Wsign-conversion, off here.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    target_compile_options(${target} PRIVATE -Wno-sign-conversion)
  endif()
  if(BRACCIO_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
