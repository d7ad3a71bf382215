# Included by the CLI test scripts: must_run(what COMMAND...) runs a command; its failing, named
# by `what`, ends the test.
function(must_run what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(rc)
    message(FATAL_ERROR "${what} failed: ${rc} ${err}")
  endif()
endfunction()
