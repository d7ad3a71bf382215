# Run by CTest: `sac eval` makes its agent with the options the checkpoint was trained with. A
# --single-q checkpoint is evaluated (with the default two critics it was refused: "1 critic(s),
# this agent 2"), and the policy acts with the products it was trained with (it used float32 for
# every checkpoint); --products overrides them. --env evaluates on another task.
set(common --env pendulum --hidden 64 --batch-size 32 --steps 300 --start-steps 200 --eval-episodes 1 -q --no-plot --overwrite)
# Runs `sac eval` on `checkpoint` with the extra arguments (ARGN); its output must name the task
# `env` and `products`.
function(expect_eval checkpoint env products)
  execute_process(COMMAND ${SAC} eval --checkpoint ${checkpoint} --episodes 2 ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(rc OR NOT out MATCHES "^${env}: mean return -?[0-9.]+ \\+- [0-9.]+ over 2 episodes \\(success rate [0-9.]+; ${products} products\\)")
    message(FATAL_ERROR "sac eval ${ARGN} of ${checkpoint}: expected ${env} and ${products} products, got ${rc}: ${out} ${err}")
  endif()
endfunction()
execute_process(COMMAND ${SAC} train ${common} --out ${WORK}/float32 RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "float32 run failed: ${rc} ${err}")
endif()
expect_eval(${WORK}/float32/checkpoint.safetensors pendulum float32)
# --env evaluates on another task of the same sizes (a Pendulum policy on box2d-pendulum); one of
# other sizes is refused naming it.
expect_eval(${WORK}/float32/checkpoint.safetensors box2d-pendulum float32 --env box2d-pendulum)
execute_process(COMMAND ${SAC} eval --checkpoint ${WORK}/float32/checkpoint.safetensors --env point-reach
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "sac eval: point-reach has observation size 4 and action size 2, the policy in [^\n]*float32/checkpoint.safetensors 3 and 1 \\(tasks of those sizes: pendulum, box2d-pendulum\\)")
  message(FATAL_ERROR "sac eval --env point-reach of a Pendulum checkpoint: expected a usage error naming the tasks of its sizes, got ${rc}: ${err}")
endif()
# A run folder given for the checkpoint is refused naming the checkpoint in it (it said "a directory").
execute_process(COMMAND ${SAC} eval --checkpoint ${WORK}/float32 RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 1 OR NOT err MATCHES "a directory \\(a run folder: its checkpoint is [^\n]*float32/checkpoint.safetensors\\)")
  message(FATAL_ERROR "sac eval --checkpoint of a run folder: expected its checkpoint named, got ${rc}: ${err}")
endif()
execute_process(COMMAND ${SAC} train ${common} --resume ${WORK}/float32 --out ${WORK}/resume-folder RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 1 OR NOT err MATCHES "cannot resume from [^\n]*float32: [^\n]*a directory \\(a run folder: its checkpoint is [^\n]*float32/checkpoint.safetensors\\)")
  message(FATAL_ERROR "sac train --resume of a run folder: expected its checkpoint named, got ${rc}: ${err}")
endif()
# A checkpoint that names no task (the library's save_checkpoint writes none) needs --env.
if(PYTHON)
  execute_process(COMMAND ${PYTHON} ${CMAKE_CURRENT_LIST_DIR}/set_metadata.py ${WORK}/float32/checkpoint.safetensors
                          ${WORK}/no-env.safetensors env RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "set_metadata.py failed: ${rc}")
  endif()
  execute_process(COMMAND ${SAC} eval --checkpoint ${WORK}/no-env.safetensors RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 2 OR NOT err MATCHES "no-env.safetensors names no task \\(it was not written by `sac train`\\): give --env")
    message(FATAL_ERROR "sac eval of a checkpoint without env: expected a usage error, got ${rc}: ${err}")
  endif()
  expect_eval(${WORK}/no-env.safetensors pendulum float32 --env pendulum)
  # What the messages quote of a checkpoint's metadata is printable: an escape sequence in a
  # crafted file's task or sizes went to the terminal as it was (ESC [ 2 J clears the screen).
  string(ASCII 27 esc)
  function(expect_quoted key value expect)  # ARGN: the command after `sac`, with FILE for the crafted checkpoint
    execute_process(COMMAND ${PYTHON} ${CMAKE_CURRENT_LIST_DIR}/set_metadata.py ${WORK}/float32/checkpoint.safetensors
                            ${WORK}/crafted.safetensors ${key} ${value} RESULT_VARIABLE rc)
    if(rc)
      message(FATAL_ERROR "set_metadata.py failed: ${rc}")
    endif()
    list(TRANSFORM ARGN REPLACE "^FILE$" ${WORK}/crafted.safetensors)
    execute_process(COMMAND ${SAC} ${ARGN} RESULT_VARIABLE rc ERROR_VARIABLE err)
    if(NOT rc OR NOT err MATCHES "${expect}" OR err MATCHES "${esc}")
      message(FATAL_ERROR "sac ${ARGN} with metadata ${key} crafted: expected '${expect}', quoted, got ${rc}: ${err}")
    endif()
  endfunction()
  expect_quoted(env "pendulum${esc}[2J" "names an unknown environment 'pendulum\\\\x1b\\[2J'" eval --checkpoint FILE)
  expect_quoted(hidden "64,64${esc}[2J" "hidden sizes \\(64,64\\\\x1b\\[2J\\) are not built" eval --checkpoint FILE)
  expect_quoted(env "pendulum${esc}[2J" "crafted.safetensors was trained on pendulum\\\\x1b\\[2J, not --env pendulum"
                train --resume FILE --env pendulum --hidden 64 --batch-size 32 --steps 400 --out ${WORK}/crafted-resume -q)
  expect_quoted(state_size "3${esc}[2J" "checkpoint is for state size 3\\\\x1b\\[2J, action size 1"
                eval --checkpoint FILE)
  # A policy of sizes that no task has (a crafted file) is refused so too.
  expect_quoted(state_size "7" "pendulum has observation size 3 and action size 1, the policy in [^\n]*crafted.safetensors 7 and 1 \\(no task here has those sizes\\)"
                eval --checkpoint FILE)
  # bench/compare and bench/small_returns read the mean return out of this output through
  # bench/small_setting.py (they broke when the output began to name the task): it must read the
  # number `sac eval` prints for the same starts.
  execute_process(COMMAND ${SAC} eval --checkpoint ${WORK}/float32/checkpoint.safetensors --episodes 100 --seed 777
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out)
  if(rc OR NOT out MATCHES "mean return (-?[0-9.]+) ")
    message(FATAL_ERROR "sac eval --episodes 100 --seed 777: ${rc}: ${out}")
  endif()
  set(printed ${CMAKE_MATCH_1})
  execute_process(COMMAND ${PYTHON} -B -c "import sys; sys.path.insert(0, sys.argv[1]); import small_setting; print('%.2f' % small_setting.fixed_start_return(sys.argv[2], sys.argv[3]))"
                          ${CMAKE_CURRENT_LIST_DIR}/../../bench ${SAC} ${WORK}/float32/checkpoint.safetensors
                  RESULT_VARIABLE rc OUTPUT_VARIABLE read ERROR_VARIABLE err OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(rc OR NOT read STREQUAL printed)
    message(FATAL_ERROR "bench/small_setting.py's fixed_start_return read '${read}' where sac eval printed ${printed}: ${rc} ${err}")
  endif()
endif()
execute_process(COMMAND ${SAC} train ${common} --single-q --out ${WORK}/single-q RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "single-Q run failed: ${rc} ${err}")
endif()
expect_eval(${WORK}/single-q/checkpoint.safetensors pendulum float32)
execute_process(COMMAND ${SAC} train ${common} --products bfloat16 --out ${WORK}/bfloat16 RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc AND err MATCHES "needs a build with AVX512-BF16")
  message(STATUS "bfloat16 skipped: ${err}")  # the build cannot train or act in bfloat16
  return()
endif()
if(rc)
  message(FATAL_ERROR "bfloat16 run failed: ${rc} ${err}")
endif()
expect_eval(${WORK}/bfloat16/checkpoint.safetensors pendulum bfloat16)
expect_eval(${WORK}/bfloat16/checkpoint.safetensors pendulum float32 --products float32)
expect_eval(${WORK}/float32/checkpoint.safetensors pendulum bfloat16 --products bfloat16)
