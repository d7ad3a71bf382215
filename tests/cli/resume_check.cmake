# Run by CTest: `sac train` for N steps in one process equals `sac train` for M < N steps, then
# `sac train --resume` in a second process, byte for byte (checkpoint and learning curve), in the
# same folder or another. A resume with no step left to train is refused and changes nothing.
# EXTRA: more options for all the runs (e.g. --products;bfloat16).
set(common --env pendulum --hidden 64 --batch-size 32 --start-steps 300 --seed 5 --eval-episodes 2 -q --no-plot ${EXTRA})
file(REMOVE_RECURSE ${WORK})
# Runs a command (ARGN); `what` failing ends the test.
function(must_run what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(rc)
    message(FATAL_ERROR "${what} failed: ${rc} ${err}")
  endif()
endfunction()
execute_process(COMMAND ${SAC} train ${common} --steps 1000 --out ${WORK}/whole RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc AND err MATCHES "needs a build with AVX512-BF16")
  message(STATUS "skipped: ${err}")  # --products bfloat16 on a build without the instructions: refused, as it must be
  return()
endif()
if(rc)
  message(FATAL_ERROR "uninterrupted run failed: ${rc} ${err}")
endif()
must_run("first part" ${SAC} train ${common} --steps 450 --out ${WORK}/parts)
# Resuming with nothing left to train is refused and changes nothing (it appended the final
# evaluation to eval.csv again and wrote --steps over options.ini).
file(READ ${WORK}/parts/eval.csv evals_before)
file(READ ${WORK}/parts/options.ini options_before)
execute_process(COMMAND ${SAC} train ${common} --steps 450 --out ${WORK}/parts --resume ${WORK}/parts/checkpoint.safetensors
  RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "is at step 450 already; --steps 450 would not continue it")
  message(FATAL_ERROR "a resume with nothing to train: expected exit code 2 and a message, got ${rc}: ${err}")
endif()
file(READ ${WORK}/parts/eval.csv evals_after)
file(READ ${WORK}/parts/options.ini options_after)
if(NOT evals_after STREQUAL evals_before OR NOT options_after STREQUAL options_before)
  message(FATAL_ERROR "a refused resume changed eval.csv or options.ini")
endif()
# Resumed into another folder: the same run, and its logs begin with their headers (they had none).
must_run("resumed part in another folder" ${SAC} train ${common} --steps 1000 --out ${WORK}/elsewhere --resume ${WORK}/parts/checkpoint.safetensors)
execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/whole/checkpoint.safetensors ${WORK}/elsewhere/checkpoint.safetensors
  RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "the run resumed in another folder differs from the uninterrupted run")
endif()
foreach(f metrics.csv eval.csv)
  file(STRINGS ${WORK}/whole/${f} header LIMIT_COUNT 1)
  file(STRINGS ${WORK}/elsewhere/${f} first LIMIT_COUNT 1)
  if(NOT first STREQUAL header)
    message(FATAL_ERROR "${f} of the run resumed in another folder begins '${first}', not its header '${header}'")
  endif()
endforeach()
# Resumed again into that folder, which now holds a run other than the checkpoint's: refused,
# nothing changed (it appended to the other run's logs and replaced its checkpoint). With
# --overwrite the folder's logs start anew: the same files again, not the run's rows twice.
file(READ ${WORK}/elsewhere/metrics.csv metrics_before)
file(SHA256 ${WORK}/elsewhere/checkpoint.safetensors checkpoint_before)
execute_process(COMMAND ${SAC} train ${common} --steps 1000 --out ${WORK}/elsewhere --resume ${WORK}/parts/checkpoint.safetensors
  RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "elsewhere holds another run \\(metrics.csv, eval.csv, checkpoint.safetensors\\), not the one of [^\n]*parts/checkpoint.safetensors")
  message(FATAL_ERROR "a resume into another run's folder: expected exit code 2 and a message, got ${rc}: ${err}")
endif()
file(READ ${WORK}/elsewhere/metrics.csv metrics_after)
file(SHA256 ${WORK}/elsewhere/checkpoint.safetensors checkpoint_after)
if(NOT metrics_after STREQUAL metrics_before OR NOT checkpoint_after STREQUAL checkpoint_before)
  message(FATAL_ERROR "a refused resume into another run's folder changed it")
endif()
must_run("resumed over another run" ${SAC} train ${common} --steps 1000 --out ${WORK}/elsewhere --overwrite --resume ${WORK}/parts/checkpoint.safetensors)
file(READ ${WORK}/elsewhere/metrics.csv metrics_after)
if(NOT metrics_after STREQUAL metrics_before)
  message(FATAL_ERROR "a resume with --overwrite into another run's folder did not start its metrics.csv anew")
endif()
must_run("resumed part" ${SAC} train ${common} --steps 1000 --out ${WORK}/parts --resume ${WORK}/parts/checkpoint.safetensors)
foreach(f checkpoint.safetensors metrics.csv)
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/whole/${f} ${WORK}/parts/${f} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "${f} differs between the uninterrupted and the resumed run")
  endif()
endforeach()
message(STATUS "resume is exact: checkpoint.safetensors and metrics.csv are identical, in another folder too")
