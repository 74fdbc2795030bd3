# Fails if any C++ source of the project differs from what clang-format would write.
file(GLOB_RECURSE sources
     ${SOURCE_DIR}/common/*.h ${SOURCE_DIR}/common/*.cc ${SOURCE_DIR}/renderer/*.h ${SOURCE_DIR}/renderer/*.cc
     ${SOURCE_DIR}/db/*.h ${SOURCE_DIR}/db/*.cc ${SOURCE_DIR}/server/*.h ${SOURCE_DIR}/server/*.cc
     ${SOURCE_DIR}/client/*.h ${SOURCE_DIR}/client/*.cc ${SOURCE_DIR}/tests/*.h ${SOURCE_DIR}/tests/*.cc
     ${SOURCE_DIR}/bench/*.h ${SOURCE_DIR}/bench/*.cc ${SOURCE_DIR}/fuzz/*.cc)
set(bad "")
foreach(file ${sources})
  execute_process(COMMAND ${CLANG_FORMAT} --style=file --dry-run -Werror ${file}
                  RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
  if(NOT rc EQUAL 0)
    list(APPEND bad ${file})
  endif()
endforeach()
if(bad)
  list(JOIN bad "\n  " listing)
  message(FATAL_ERROR "clang-format disagrees with (run deploy/format.sh):\n  ${listing}")
endif()
list(LENGTH sources count)
message(STATUS "format check: ${count} files formatted")
