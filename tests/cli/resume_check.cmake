# Run by CTest: `sac train` for N steps in one process equals `sac train` for M < N steps, then
# `sac train --resume` in a second process, byte for byte (checkpoint and learning curve).
# EXTRA: more options for all three runs (e.g. --products;bfloat16).
set(common --env pendulum --hidden 64 --batch-size 32 --start-steps 300 --seed 5 --eval-episodes 2 -q --no-plot ${EXTRA})
file(REMOVE_RECURSE ${WORK})
execute_process(COMMAND ${SAC} train ${common} --steps 1000 --out ${WORK}/whole RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc AND err MATCHES "needs a build with AVX512-BF16")
  message(STATUS "skipped: ${err}")  # --products bfloat16 on a build without the instructions: refused, as it must be
  return()
endif()
if(rc)
  message(FATAL_ERROR "uninterrupted run failed: ${rc} ${err}")
endif()
execute_process(COMMAND ${SAC} train ${common} --steps 450 --out ${WORK}/parts RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "first part failed: ${rc}")
endif()
execute_process(COMMAND ${SAC} train ${common} --steps 1000 --out ${WORK}/parts --resume ${WORK}/parts/checkpoint.safetensors
  RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "resumed part failed: ${rc}")
endif()
foreach(f checkpoint.safetensors metrics.csv)
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/whole/${f} ${WORK}/parts/${f} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "${f} differs between the uninterrupted and the resumed run")
  endif()
endforeach()
message(STATUS "resume is exact: checkpoint.safetensors and metrics.csv are identical")
