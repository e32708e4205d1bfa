# Warning flags for natmo's own targets (not for generated protobuf code).
function(natmo_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wshadow -Wnon-virtual-dtor -Wpedantic)
  if(NATMO_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
