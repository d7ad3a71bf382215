# Run by CTest: `sac train` for N steps in one process equals `sac train` for M < N steps, then
# `sac train --resume` in a second process, byte for byte (checkpoint and learning curve), in the
# same folder or another. A resume with no step left to train is refused and changes nothing; one
# with other options than the checkpoint's names them.
# EXTRA: more options for all the runs (e.g. --products;bfloat16).
set(common --env pendulum --hidden 64 --batch-size 32 --start-steps 300 --seed 5 --eval-episodes 2 -q --no-plot ${EXTRA})
file(REMOVE_RECURSE ${WORK})
include(${CMAKE_CURRENT_LIST_DIR}/must_run.cmake)
execute_process(COMMAND ${SAC} train ${common} --steps 1000 --out ${WORK}/whole RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc AND err MATCHES "needs a build with AVX512-BF16")
  message(STATUS "skipped: ${err}")  # --products bfloat16 on a build without the instructions: refused, as it must be
  return()
endif()
if(rc)
  message(FATAL_ERROR "uninterrupted run failed: ${rc} ${err}")
endif()
# Runs the command after COMMAND, which must exit with 2 (a usage error) with a message matching
# `expect`, and change none of the files after KEEPS.
function(must_refuse what expect)
  cmake_parse_arguments(PARSE_ARGV 2 R "" "" "KEEPS;COMMAND")
  set(before "")
  foreach(f IN LISTS R_KEEPS)
    file(SHA256 ${f} h)
    list(APPEND before ${h})
  endforeach()
  execute_process(COMMAND ${R_COMMAND} RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 2 OR NOT err MATCHES "${expect}")
    message(FATAL_ERROR "${what}: expected exit code 2 and a message matching '${expect}', got ${rc}: ${err}")
  endif()
  set(after "")
  foreach(f IN LISTS R_KEEPS)
    file(SHA256 ${f} h)
    list(APPEND after ${h})
  endforeach()
  if(NOT after STREQUAL before)
    message(FATAL_ERROR "${what}, refused, changed one of ${R_KEEPS}")
  endif()
endfunction()
must_run("first part" ${SAC} train ${common} --steps 450 --out ${WORK}/parts)
# Resuming with nothing left to train is refused and changes nothing (it appended the final
# evaluation to eval.csv again and wrote --steps over options.ini).
must_refuse("a resume with nothing to train" "is at step 450 already; --steps 450 would not continue it"
  KEEPS ${WORK}/parts/eval.csv ${WORK}/parts/options.ini
  COMMAND ${SAC} train ${common} --steps 450 --out ${WORK}/parts --resume ${WORK}/parts/checkpoint.safetensors)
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
must_refuse("a resume into another run's folder"
  "elsewhere holds another run \\(metrics.csv, eval.csv, checkpoint.safetensors\\), not the one of [^\n]*parts/checkpoint.safetensors: resume in the checkpoint's folder \\(--out [^\n]*parts\\)"
  KEEPS ${WORK}/elsewhere/metrics.csv ${WORK}/elsewhere/eval.csv ${WORK}/elsewhere/checkpoint.safetensors
  COMMAND ${SAC} train ${common} --steps 1000 --out ${WORK}/elsewhere --resume ${WORK}/parts/checkpoint.safetensors)
must_run("resumed over another run" ${SAC} train ${common} --steps 1000 --out ${WORK}/elsewhere --overwrite --resume ${WORK}/parts/checkpoint.safetensors)
file(READ ${WORK}/elsewhere/metrics.csv metrics_after)
if(NOT metrics_after STREQUAL metrics_before)
  message(FATAL_ERROR "a resume with --overwrite into another run's folder did not start its metrics.csv anew")
endif()
# A resume with options other than the checkpoint's says which (one without --config went on with
# the defaults unsaid); a resume with the same options says nothing of them.
set(loud ${common})
list(REMOVE_ITEM loud -q)
execute_process(COMMAND ${SAC} train ${loud} --steps 460 --actor-lr 0.001 --gamma 0.9 --out ${WORK}/changed
                        --resume ${WORK}/parts/checkpoint.safetensors RESULT_VARIABLE rc OUTPUT_QUIET ERROR_VARIABLE err)
if(rc OR NOT err MATCHES "resuming with options other than the checkpoint's: actor-lr, gamma \\(--config [^\n]*parts/options.ini resumes")
  message(FATAL_ERROR "a resume with another actor-lr and gamma: expected them named, got ${rc}: ${err}")
endif()
execute_process(COMMAND ${SAC} train ${loud} --steps 460 --out ${WORK}/same --resume ${WORK}/parts/checkpoint.safetensors
                RESULT_VARIABLE rc OUTPUT_QUIET ERROR_VARIABLE err)
if(rc OR err MATCHES "resuming with options")
  message(FATAL_ERROR "a resume with the checkpoint's options: expected no word of them, got ${rc}: ${err}")
endif()
# options.ini is the run: a run made from it alone writes the same logs and checkpoint (it lacked
# --log-every, --checkpoint-every and --no-buffer), and it keeps each value's bits, so a resume with
# it names no option (written with ten digits, this gamma and actor-lr read back as other options).
must_run("a run with many-digit options" ${SAC} train ${common} --gamma 0.99123456789012 --actor-lr 0.000312345678901 --steps 320
  --log-every 7 --checkpoint-every 160 --no-buffer --out ${WORK}/digits)
must_run("a run from its options.ini" ${SAC} train --config ${WORK}/digits/options.ini -q --no-plot --out ${WORK}/digits-again)
foreach(f checkpoint.safetensors metrics.csv eval.csv options.ini)
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/digits/${f} ${WORK}/digits-again/${f} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "${f} differs between a run and the run made from its options.ini")
  endif()
endforeach()
execute_process(COMMAND ${SAC} train --config ${WORK}/digits/options.ini ${loud} --steps 330 --out ${WORK}/digits
                        --resume ${WORK}/digits/checkpoint.safetensors RESULT_VARIABLE rc OUTPUT_QUIET ERROR_VARIABLE err)
if(rc OR err MATCHES "options other than")
  message(FATAL_ERROR "a resume with the run's options.ini: expected no word of the options, got ${rc}: ${err}")
endif()
# A --single-q run resumed without it: the load refuses the file (two critics against one), and
# the message names the option and the run's options.ini, with which the resume goes on.
must_run("a single-Q run" ${SAC} train ${common} --single-q --steps 320 --out ${WORK}/single)
execute_process(COMMAND ${SAC} train ${common} --steps 330 --out ${WORK}/single --resume ${WORK}/single/checkpoint.safetensors
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 1 OR NOT err MATCHES "twin_critics differs\\)\nsac train: options other than the checkpoint's: twin-critics \\(--config [^\n]*single/options.ini resumes")
  message(FATAL_ERROR "a single-Q run resumed with two critics: expected exit code 1 and twin-critics named, got ${rc}: ${err}")
endif()
must_run("a single-Q run resumed with its options.ini"
  ${SAC} train --config ${WORK}/single/options.ini ${common} --steps 330 --out ${WORK}/single --resume ${WORK}/single/checkpoint.safetensors)
must_run("resumed part" ${SAC} train ${common} --steps 1000 --out ${WORK}/parts --resume ${WORK}/parts/checkpoint.safetensors)
foreach(f checkpoint.safetensors metrics.csv)
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/whole/${f} ${WORK}/parts/${f} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "${f} differs between the uninterrupted and the resumed run")
  endif()
endforeach()
message(STATUS "resume is exact: checkpoint.safetensors and metrics.csv are identical, in another folder too")
