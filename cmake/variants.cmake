# The core's variants: which are built (adaptmpc_select_variants), with which
# target flags (adaptmpc_variant_flags), and which instruction sets each
# needs at run time (adaptmpc_variant_features, read from the compiler's own
# predefined macros for those flags, so "native" says what the build
# machine's CPU gave it).
include(CheckCXXCompilerFlag)

if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set(ADAPTMPC_X86_64 ON)
else()
  set(ADAPTMPC_X86_64 OFF)
endif()

set(ADAPTMPC_KNOWN_VARIANTS native generic x86_64 x86_64_v2 x86_64_v3 x86_64_v4)

function(adaptmpc_variant_flags variant out)
  if(variant STREQUAL "native")
    set(flags -march=native)
  elseif(variant STREQUAL "generic")
    set(flags "")
  elseif(variant STREQUAL "x86_64")
    set(flags -march=x86-64 -mtune=generic)
  elseif(variant MATCHES "^x86_64_v([234])$")
    set(flags -march=x86-64-v${CMAKE_MATCH_1} -mtune=generic)
  else()
    message(FATAL_ERROR "unknown core variant '${variant}'; known: ${ADAPTMPC_KNOWN_VARIANTS}")
  endif()
  set(${out} "${flags}" PARENT_SCOPE)
endfunction()

function(adaptmpc_select_variants out)
  if(ADAPTMPC_VARIANTS)
    set(selected ${ADAPTMPC_VARIANTS})
  elseif(ADAPTMPC_NATIVE)
    check_cxx_compiler_flag("-march=native" ADAPTMPC_HAS_MARCH_NATIVE)
    if(ADAPTMPC_HAS_MARCH_NATIVE)
      set(selected native)
    else()
      set(selected generic)
    endif()
  elseif(ADAPTMPC_X86_64)
    # The baseline always; the wider ones where the compiler knows them
    # (GCC 11, Clang 12 and newer).
    set(selected x86_64)
    foreach(level 3 4)
      check_cxx_compiler_flag("-march=x86-64-v${level}" ADAPTMPC_HAS_X86_64_V${level})
      if(ADAPTMPC_HAS_X86_64_V${level})
        list(APPEND selected x86_64_v${level})
      endif()
    endforeach()
  else()
    set(selected generic)
  endif()
  foreach(variant IN LISTS selected)
    adaptmpc_variant_flags(${variant} unused)  # refuses unknown names
  endforeach()
  set(${out} ${selected} PARENT_SCOPE)
endfunction()

# The x86 instruction sets each variant needs: all of those its flags let
# the compiler use (cmake/variant_features.cmake, from the compiler's
# predefined macros and the table in cpp/bindings/x86_features.hpp, which
# adaptmpc._cpu tests the CPU against).
include(${CMAKE_CURRENT_LIST_DIR}/variant_features.cmake)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${ADAPTMPC_X86_FEATURE_TABLE}")

function(adaptmpc_variant_features variant flags out)
  set(features "")
  if(ADAPTMPC_X86_64)
    adaptmpc_x86_features("${CMAKE_CXX_COMPILER}" "${flags}" features)
  endif()
  set(${out} "${features}" PARENT_SCOPE)
endfunction()
