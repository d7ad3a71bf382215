# Run by CTest: `sac train` without --threads uses both cores when the process may run on two or
# more CPUs, and one thread when it may run on one (taskset -c N); options.ini records the count.
# `sac ablate` keeps one thread per run. An explicit --threads wins.
set(common --env point-reach --hidden 64 --batch-size 32 --steps 40 --start-steps 40 --eval-episodes 1 -q --no-plot)
file(REMOVE_RECURSE ${WORK})

# Runs the command (ARGN), then expects `threads = <expected>` in <dir>/options.ini.
function(expect_threads what expected dir)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "${what}: the command failed: ${rc}")
  endif()
  file(STRINGS ${dir}/options.ini line REGEX "^threads = ")
  if(NOT line STREQUAL "threads = ${expected}")
    message(FATAL_ERROR "${what}: expected 'threads = ${expected}' in ${dir}/options.ini, found '${line}'")
  endif()
endfunction()

execute_process(COMMAND nproc OUTPUT_VARIABLE cpus OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "nproc failed: ${rc}")
endif()
if(cpus GREATER_EQUAL 2)
  set(expected 2)
else()
  set(expected 1)
endif()
expect_threads("default on ${cpus} CPUs" ${expected} ${WORK}/default ${SAC} train ${common} --out ${WORK}/default)

# One CPU of those this process may use (CPU 0 need not be one of them, in a container).
execute_process(COMMAND sh -c "${TASKSET} -cp $$" OUTPUT_VARIABLE affinity RESULT_VARIABLE rc)
if(rc OR NOT affinity MATCHES "list: ([0-9]+)")
  message(FATAL_ERROR "taskset -cp failed (${rc}): ${affinity}")
endif()
set(cpu ${CMAKE_MATCH_1})
expect_threads("default on one CPU (taskset -c ${cpu})" 1 ${WORK}/one-cpu
               ${TASKSET} -c ${cpu} ${SAC} train ${common} --out ${WORK}/one-cpu)

expect_threads("explicit --threads 2 on one CPU" 2 ${WORK}/explicit
               ${TASKSET} -c ${cpu} ${SAC} train ${common} --threads 2 --out ${WORK}/explicit)

expect_threads("ablate's runs" 1 ${WORK}/ablate/auto-alpha-seed0 ${SAC} ablate ${common} --seeds 1 --out ${WORK}/ablate)
message(STATUS "default threads: ${expected} on ${cpus} CPUs, 1 under taskset -c ${cpu}, 1 per ablate run")
