# Warning flags for natmo's own targets (not for generated protobuf code).
function(natmo_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wshadow -Wnon-virtual-dtor -Wpedantic)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12's -Wrestrict misfires on inlined std::string concatenation (GCC bug 105651).
    target_compile_options(${target} PRIVATE -Wno-restrict)
  endif()
  if(NATMO_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
