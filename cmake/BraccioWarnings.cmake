# braccio_warnings(<target>): the warning set every host target builds with.
function(braccio_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wconversion
    -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual
    -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough)
  if(BRACCIO_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
