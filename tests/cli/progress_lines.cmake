# Run by CTest: `sac train` into a pipe prints plain progress lines, one per step shown, at steps
# that only go up, ending at the run's last step. Pendulum's episodes end on every 200th step, so
# the run's last step is an episode's end too: its line stood twice, the periodic one and the
# run's closing one.
file(REMOVE_RECURSE ${WORK})
execute_process(COMMAND ${SAC} train --env pendulum --hidden 64 --batch-size 32 --steps 2000 --start-steps 1000 --no-plot
                        --out ${WORK}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "sac train failed: ${rc} ${err}")
endif()
string(REGEX MATCHALL "(^|\n)step [0-9]+/2000 " lines "${out}")
set(steps "")
set(last -1)
foreach(line IN LISTS lines)
  string(REGEX REPLACE "^\n?step ([0-9]+)/2000 $" "\\1" step "${line}")
  if(NOT step GREATER last)
    message(FATAL_ERROR "progress line of step ${step} after one of step ${last}:\n${out}")
  endif()
  set(last ${step})
  list(APPEND steps ${step})
endforeach()
if(NOT steps STREQUAL "200;1000;2000")
  message(FATAL_ERROR "expected progress lines at steps 200, 1000 and 2000, got '${steps}':\n${out}")
endif()
