# The x86 instruction sets that a variant's target flags let the compiler
# use, and so that a CPU must have to run it: every instruction-set macro the
# compiler predefines for those flags beyond those of the x86-64 baseline
# (-march=x86-64), named as cpp/bindings/x86_features.hpp names them (the
# table adaptmpc._cpu tests the CPU against). For -march=native that is what
# the build machine's CPU gave the compiler, all of it (LZCNT, MOVBE, F16C
# and the rest, not only the vector sets).
#
# Included by cmake/variants.cmake; also a script, to see a variant's list
# without building it:
#   cmake -DCOMPILER=c++ "-DFLAGS=-march=x86-64-v3;-mtune=generic" -P cmake/variant_features.cmake
# prints "avx,avx2,...", comma-separated.

get_filename_component(ADAPTMPC_X86_FEATURE_TABLE "${CMAKE_CURRENT_LIST_DIR}/../cpp/bindings/x86_features.hpp" ABSOLUTE)

# The compiler's predefined macros for `flags` (its `-dM -E` output).
function(adaptmpc_compiler_macros compiler flags out)
  execute_process(
    COMMAND ${compiler} ${flags} -dM -E -x c++ -
    INPUT_FILE /dev/null
    OUTPUT_VARIABLE macros
    ERROR_VARIABLE errors
    RESULT_VARIABLE status)
  if(NOT status EQUAL 0)
    string(JOIN " " flag_text ${flags})
    message(FATAL_ERROR "could not read the compiler's macros for the flags '${flag_text}' (${compiler}): ${errors}")
  endif()
  set(${out} "${macros}" PARENT_SCOPE)
endfunction()

# The comma-separated names of the instruction sets `flags` let `compiler`
# use beyond the x86-64 baseline. A macro of an instruction set that the
# table lacks is recorded under its own name (lower case), which no CPU is
# found to have, with a warning: the variant is refused rather than run on a
# CPU that may lack it, until the table lists it.
function(adaptmpc_x86_features compiler flags out)
  adaptmpc_compiler_macros("${compiler}" "${flags}" macros)
  adaptmpc_compiler_macros("${compiler}" "-march=x86-64" baseline)
  file(STRINGS "${ADAPTMPC_X86_FEATURE_TABLE}" rows REGEX "^ADAPTMPC_X86_FEATURE\\(")
  set(features "")
  set(known "")
  foreach(row IN LISTS rows)
    if(NOT row MATCHES "^ADAPTMPC_X86_FEATURE\\(\"([^\"]+)\", *\"([^\"]+)\"")
      message(FATAL_ERROR "cannot read this row of ${ADAPTMPC_X86_FEATURE_TABLE}: ${row}")
    endif()
    set(name "${CMAKE_MATCH_1}")
    set(macro "${CMAKE_MATCH_2}")
    list(APPEND known "${macro}")
    if(macros MATCHES "#define ${macro} " AND NOT baseline MATCHES "#define ${macro} ")
      list(APPEND features "${name}")
    endif()
  endforeach()
  # Instruction-set macros (__NAME__ defined as 1) the table does not know.
  string(REGEX MATCHALL "#define __[A-Z0-9][A-Z0-9_]*__ 1\n" defined "${macros}")
  foreach(line IN LISTS defined)
    string(REGEX REPLACE "#define (__[A-Z0-9_]+__) 1\n" "\\1" macro "${line}")
    if(NOT macro IN_LIST known AND NOT baseline MATCHES "#define ${macro} ")
      string(REGEX REPLACE "^__(.*)__$" "\\1" name "${macro}")
      string(TOLOWER "${name}" name)
      string(JOIN " " flag_text ${flags})
      message(WARNING "the flags '${flag_text}' let the compiler use ${macro}, which ${ADAPTMPC_X86_FEATURE_TABLE} does "
                      "not list: recorded as the need '${name}', which no CPU is found to have (add it to the table)")
      list(APPEND features "${name}")
    endif()
  endforeach()
  list(REMOVE_DUPLICATES features)
  string(REPLACE ";" "," features "${features}")
  set(${out} "${features}" PARENT_SCOPE)
endfunction()

if(CMAKE_SCRIPT_MODE_FILE AND CMAKE_SCRIPT_MODE_FILE STREQUAL CMAKE_CURRENT_LIST_FILE)
  if(NOT DEFINED COMPILER)
    message(FATAL_ERROR "usage: cmake -DCOMPILER=c++ -DFLAGS=-march=x86-64-v3 -P ${CMAKE_CURRENT_LIST_FILE}")
  endif()
  adaptmpc_x86_features("${COMPILER}" "${FLAGS}" features)
  execute_process(COMMAND ${CMAKE_COMMAND} -E echo "${features}")
endif()
