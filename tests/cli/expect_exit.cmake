# Run by CTest: CMD with ARGS must exit with code CODE (2, a usage error, unless given) and print a
# message (on stderr, or stdout for --help); when EXPECT is given, the message must match that
# regular expression.
if(NOT DEFINED CODE)
  set(CODE 2)
endif()
execute_process(COMMAND ${CMD} ${ARGS} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL CODE)
  message(FATAL_ERROR "expected exit code ${CODE}, got ${rc}: ${out}${err}")
endif()
if(CODE EQUAL 0)
  set(err "${out}${err}")
endif()
if(err STREQUAL "")
  message(FATAL_ERROR "no message")
endif()
if(DEFINED EXPECT AND NOT err MATCHES "${EXPECT}")
  message(FATAL_ERROR "the message does not match '${EXPECT}': ${err}")
endif()
