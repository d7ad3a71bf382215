# Run by CTest: CMD with ARGS must exit with code 2 (a usage error) and print a message on stderr;
# when EXPECT is given, the message must match that regular expression.
execute_process(COMMAND ${CMD} ${ARGS} RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2)
  message(FATAL_ERROR "expected exit code 2, got ${rc}: ${err}")
endif()
if(err STREQUAL "")
  message(FATAL_ERROR "no message on stderr")
endif()
if(DEFINED EXPECT AND NOT err MATCHES "${EXPECT}")
  message(FATAL_ERROR "stderr does not match '${EXPECT}': ${err}")
endif()
