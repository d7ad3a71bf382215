# Run by CTest: a training that diverges (learning rates of 1e12) stops with exit code 1 and an
# error naming the step, and the checkpoint saved before it stays the one to go back to: sac eval
# reads it. SAC is the `sac` command, WORK a scratch folder.
file(REMOVE_RECURSE ${WORK})
execute_process(COMMAND ${SAC} train --env pendulum --hidden 64 --batch-size 32 --steps 1000 --start-steps 200
                        --checkpoint-every 200 --actor-lr 1e12 --critic-lr 1e12 --threads 1 --quiet --no-plot --out ${WORK}
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 1)
  message(FATAL_ERROR "a diverging run exited with ${rc}, not 1: ${err}")
endif()
if(NOT err MATCHES "sac train: non_finite: training step [0-9]+[^\n]*: training diverged")
  message(FATAL_ERROR "a diverging run did not say so: ${err}")
endif()
execute_process(COMMAND ${SAC} eval --checkpoint ${WORK}/checkpoint.safetensors --episodes 2
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT out MATCHES "mean return -?[0-9.]+ \\+- [0-9.]+ over 2 episodes")
  message(FATAL_ERROR "the checkpoint saved before the divergence does not evaluate (exit ${rc}): ${out}${err}")
endif()
