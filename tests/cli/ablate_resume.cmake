# Run by CTest: `sac ablate --resume` continues a stopped ablation to the table of the ablation
# never stopped, byte for byte (the table and every run's checkpoint and logs), whatever state
# each run was left in: finished, finished with its final evaluation lost, stopped at a
# checkpoint, stopped before its first one, or never started. (A stopped ablation left its runs
# for `sac train --resume` one by one, and `sac ablate` again refused their folders.) A run of
# other options than the ablation's is refused before any run starts, changing nothing.
include(${CMAKE_CURRENT_LIST_DIR}/must_run.cmake)
set(common --env point-reach --hidden 64 --batch-size 32 --start-steps 100 --log-every 10 --seeds 2 --eval-episodes 2 --jobs 2 --quiet
           --no-plot)
file(REMOVE_RECURSE ${WORK})
must_run("the ablation never stopped" ${SAC} ablate ${common} --steps 300 --out ${WORK}/whole)
must_run("a shorter ablation" ${SAC} ablate ${common} --steps 200 --out ${WORK}/stopped)
# The shorter ablation's runs have their checkpoints at step 200 (they resume from there); then:
file(REMOVE_RECURSE ${WORK}/stopped/auto-alpha-seed0 ${WORK}/stopped/no-entropy-seed0 ${WORK}/stopped/ablation.csv)
file(COPY ${WORK}/whole/auto-alpha-seed0 DESTINATION ${WORK}/stopped)  # finished
file(COPY ${WORK}/whole/no-entropy-seed0 DESTINATION ${WORK}/stopped)  # finished, its final evaluation lost:
file(STRINGS ${WORK}/whole/no-entropy-seed0/eval.csv rows)
list(POP_BACK rows)
list(JOIN rows "\n" rows)
file(WRITE ${WORK}/stopped/no-entropy-seed0/eval.csv "${rows}\n")
file(REMOVE ${WORK}/stopped/fixed-alpha-0.2-seed0/checkpoint.safetensors)  # stopped before its first save
file(REMOVE_RECURSE ${WORK}/stopped/single-q-seed1)  # never started
# The rows of the first 200 steps stay in the logs of the runs resumed from step 200, and the
# final evaluation of step 200 with them: those logs are compared from the step after.
function(rows_after file step out)
  file(STRINGS ${file} rows)
  set(kept "")
  foreach(row IN LISTS rows)
    if(row MATCHES "^(episode,|update,)?([0-9]+),")
      if(CMAKE_MATCH_2 GREATER step)
        list(APPEND kept "${row}")
      endif()
    endif()
  endforeach()
  set(${out} "${kept}" PARENT_SCOPE)
endfunction()

# Other options than the ablation's: refused before any run starts, nothing changed.
file(SHA256 ${WORK}/stopped/auto-alpha-seed1/checkpoint.safetensors before)
execute_process(COMMAND ${SAC} ablate ${common} --steps 300 --gamma 0.9 --resume --out ${WORK}/stopped
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "auto-alpha-seed0/checkpoint.safetensors was trained with other options than this ablation's: gamma")
  message(FATAL_ERROR "an ablation resumed with another gamma: expected exit code 2 and gamma named, got ${rc}: ${err}")
endif()
file(SHA256 ${WORK}/stopped/auto-alpha-seed1/checkpoint.safetensors after)
if(NOT after STREQUAL before OR EXISTS ${WORK}/stopped/single-q-seed1)
  message(FATAL_ERROR "an ablation refused for its options changed its runs")
endif()
# Without --resume the folders are refused, as before.
execute_process(COMMAND ${SAC} ablate ${common} --steps 300 --out ${WORK}/stopped RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "already holds a run")
  message(FATAL_ERROR "an ablation over a stopped one without --resume: expected it refused, got ${rc}: ${err}")
endif()

must_run("the stopped ablation resumed" ${SAC} ablate ${common} --steps 300 --resume --out ${WORK}/stopped)
execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/whole/ablation.csv ${WORK}/stopped/ablation.csv RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "ablation.csv differs between the ablation never stopped and the one resumed")
endif()
foreach(mode auto-alpha fixed-alpha-0.2 no-entropy single-q)
  foreach(seed 0 1)
    set(run ${mode}-seed${seed})
    execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/whole/${run}/checkpoint.safetensors
                            ${WORK}/stopped/${run}/checkpoint.safetensors RESULT_VARIABLE rc)
    if(rc)
      message(FATAL_ERROR "${run}'s checkpoint differs between the ablation never stopped and the one resumed")
    endif()
    foreach(log metrics.csv eval.csv)
      rows_after(${WORK}/whole/${run}/${log} 200 want)
      rows_after(${WORK}/stopped/${run}/${log} 200 got)
      if(NOT got STREQUAL want)
        message(FATAL_ERROR "${run}'s ${log} differs after step 200 between the ablation never stopped and the one resumed")
      endif()
    endforeach()
  endforeach()
endforeach()
