# Run by CTest: `sac eval` makes its agent with the options the checkpoint was trained with. A
# --single-q checkpoint is evaluated (with the default two critics it was refused: "1 critic(s),
# this agent 2"), and the policy acts with the products it was trained with (it used float32 for
# every checkpoint); --products overrides them.
set(common --env pendulum --hidden 64 --batch-size 32 --steps 300 --start-steps 200 --eval-episodes 1 -q --no-plot --overwrite)
# Runs `sac eval` on `checkpoint` with the extra arguments (ARGN); its output must name `products`.
function(expect_eval_products checkpoint products)
  execute_process(COMMAND ${SAC} eval --checkpoint ${checkpoint} --episodes 2 ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(rc OR NOT out MATCHES "over 2 episodes \\(success rate [0-9.]+; ${products} products\\)")
    message(FATAL_ERROR "sac eval ${ARGN} of ${checkpoint}: expected ${products} products, got ${rc}: ${out} ${err}")
  endif()
endfunction()
execute_process(COMMAND ${SAC} train ${common} --out ${WORK}/float32 RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "float32 run failed: ${rc} ${err}")
endif()
expect_eval_products(${WORK}/float32/checkpoint.safetensors float32)
execute_process(COMMAND ${SAC} train ${common} --single-q --out ${WORK}/single-q RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "single-Q run failed: ${rc} ${err}")
endif()
expect_eval_products(${WORK}/single-q/checkpoint.safetensors float32)
execute_process(COMMAND ${SAC} train ${common} --products bfloat16 --out ${WORK}/bfloat16 RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc AND err MATCHES "needs a build with AVX512-BF16")
  message(STATUS "bfloat16 skipped: ${err}")  # the build cannot train or act in bfloat16
  return()
endif()
if(rc)
  message(FATAL_ERROR "bfloat16 run failed: ${rc} ${err}")
endif()
expect_eval_products(${WORK}/bfloat16/checkpoint.safetensors bfloat16)
expect_eval_products(${WORK}/bfloat16/checkpoint.safetensors float32 --products float32)
expect_eval_products(${WORK}/float32/checkpoint.safetensors bfloat16 --products bfloat16)
