# Run by CTest: sac train into a run folder whose metrics.csv is /dev/full (every write fails with
# ENOSPC, as on a full disk) must fail with exit code 1 and say which file, not report success.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
file(CREATE_LINK /dev/full ${WORK}/metrics.csv SYMBOLIC)
execute_process(COMMAND ${SAC} train --env pendulum --steps 300 --start-steps 100 --out ${WORK} --overwrite --quiet --no-plot
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 1)
  message(FATAL_ERROR "expected exit code 1, got ${rc}: ${err}")
endif()
if(NOT err MATCHES "writing .*metrics.csv or .*eval.csv failed")
  message(FATAL_ERROR "no message naming the log files: ${err}")
endif()
