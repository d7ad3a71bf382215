# Run by CTest: a run stopped after its last checkpoint (killed, say), whose logs go past the
# checkpoint's step and end in a line cut short, resumed in its folder, leaves the same
# metrics.csv, eval.csv and checkpoint as the run that was never stopped, byte for byte. The
# resume drops the rows past its step and the cut line, and says so: it appended after them, so
# those steps stood twice and the cut line ran into the next row, which `sac plot` refused.
# The checkpoint comes from a run that ended at step 400, an evaluation step: its final
# evaluation is in the checkpoint as the periodic one is in the longer run's (every evaluation
# after a resume drew other seeds before). A temporary file left by a stop during a save goes.
set(common --env pendulum --hidden 64 --batch-size 32 --start-steps 300 --seed 7 --eval-episodes 2 --eval-every 200
           --checkpoint-every 400 -q --no-plot)
file(REMOVE_RECURSE ${WORK})
include(${CMAKE_CURRENT_LIST_DIR}/must_run.cmake)
must_run("the run never stopped" ${SAC} train ${common} --steps 1000 --out ${WORK}/whole)
must_run("the first 400 steps" ${SAC} train ${common} --steps 400 --out ${WORK}/first)
# The checkpoint of step 400 beside the whole run's logs cut at about 70% of their bytes, in the
# middle of a row: what a run killed near step 700 leaves (its logs reach each chunk's end, its
# checkpoint the last save).
file(MAKE_DIRECTORY ${WORK}/stopped)
file(COPY_FILE ${WORK}/first/checkpoint.safetensors ${WORK}/stopped/checkpoint.safetensors)
file(COPY_FILE ${WORK}/first/options.ini ${WORK}/stopped/options.ini)
foreach(f metrics.csv eval.csv)
  file(READ ${WORK}/whole/${f} text)
  string(LENGTH "${text}" n)
  math(EXPR cut "${n} * 7 / 10")
  string(SUBSTRING "${text}" 0 ${cut} text)
  if(text MATCHES "\n$")
    string(APPEND text "1")  # a cut row, never a whole one
  endif()
  file(WRITE ${WORK}/stopped/${f} "${text}")
endforeach()
# A run killed while saving leaves its temporary file (the checkpoint's can be tens of MB): the
# resume removes it, and nothing else of the folder's.
file(WRITE ${WORK}/stopped/checkpoint.safetensors.tmp-4194399 "a part of a checkpoint")
file(WRITE ${WORK}/stopped/notes.txt "the user's")
set(loud ${common})
list(REMOVE_ITEM loud -q)
execute_process(COMMAND ${SAC} train ${loud} --steps 1000 --out ${WORK}/stopped --resume ${WORK}/stopped/checkpoint.safetensors
                RESULT_VARIABLE rc OUTPUT_QUIET ERROR_VARIABLE err)
if(rc OR NOT err MATCHES "dropped [0-9]+ log lines past the checkpoint's step 400")
  message(FATAL_ERROR "the resume of the stopped run: expected it to say what it dropped, got ${rc}: ${err}")
endif()
foreach(f metrics.csv eval.csv checkpoint.safetensors)
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/whole/${f} ${WORK}/stopped/${f} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "${f} differs between the run never stopped and the one stopped near step 700 and resumed")
  endif()
endforeach()
if(EXISTS ${WORK}/stopped/checkpoint.safetensors.tmp-4194399 OR NOT EXISTS ${WORK}/stopped/notes.txt)
  message(FATAL_ERROR "the resume did not remove the stale temporary file, or removed another")
endif()
# Logs that end at the checkpoint's step, as after Ctrl-C or a finished run: nothing dropped or said.
execute_process(COMMAND ${SAC} train ${loud} --steps 1200 --out ${WORK}/whole --resume ${WORK}/whole/checkpoint.safetensors
                RESULT_VARIABLE rc OUTPUT_QUIET ERROR_VARIABLE err)
if(rc OR err MATCHES "dropped")
  message(FATAL_ERROR "a resume of a finished run: expected nothing dropped, got ${rc}: ${err}")
endif()
