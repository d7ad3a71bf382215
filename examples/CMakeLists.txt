# Examples: built with the project and run by the tests (label `example`) with small step counts.
# sac_example(<name> <libs...>)
function(sac_example name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} sac_warnings)
endfunction()
sac_example(fit_sine sac::nn)
sac_example(train_pendulum sac::sac)
sac_example(compare_algorithms sac::sac)
sac_example(custom_env sac::sac)

# The command-line application.
find_package(CLI11 REQUIRED)
add_executable(sac_cli sac/main.cpp sac/train.cpp sac/runs_h64.cpp sac/runs_h256.cpp sac/plot.cpp)
set_target_properties(sac_cli PROPERTIES OUTPUT_NAME sac)
target_link_libraries(sac_cli PRIVATE sac::sac CLI11::CLI11 Threads::Threads sac_warnings)
if(SAC_BUILD_TESTS)
  add_test(NAME example_fit_sine COMMAND fit_sine 300)
  add_test(NAME example_train_pendulum
    COMMAND train_pendulum --steps 600 --start-steps 300 --eval-every 0 --out ${CMAKE_BINARY_DIR}/runs/example)
  add_test(NAME example_custom_env COMMAND custom_env 800)
  # SAC, TD3 and DDPG through the same loop, PPO through its own (two rollouts): each run's
  # evaluations and the summary table
  add_test(NAME example_compare_algorithms
    COMMAND compare_algorithms --steps 700 --ppo-steps 4096 --start-steps 300 --seeds 1 --eval-every 350)
  set_tests_properties(example_compare_algorithms PROPERTIES
    PASS_REGULAR_EXPRESSION "td3,0,700,.*ddpg,0,700,.*ppo,0,4096,.*\nddpg +700 +-?[0-9].*\nppo +4096 +-?[0-9]")
  set_tests_properties(example_fit_sine example_train_pendulum example_custom_env example_compare_algorithms PROPERTIES LABELS example)
  # A bad flag is a usage error with exit code 2.
  add_test(NAME example_train_pendulum_bad_flag COMMAND train_pendulum --stepz 10)
  set_tests_properties(example_train_pendulum_bad_flag PROPERTIES LABELS example WILL_FAIL TRUE)
  # A step count that is not a whole number is a usage error (atoi read "12abc" as 12, "abc" as 0).
  add_test(NAME example_fit_sine_bad_steps COMMAND fit_sine 12abc)
  add_test(NAME example_custom_env_bad_steps COMMAND custom_env abc)
  add_test(NAME example_compare_algorithms_fractional_steps COMMAND compare_algorithms --steps 1e30)
  set_tests_properties(example_fit_sine_bad_steps example_custom_env_bad_steps PROPERTIES LABELS example
    PASS_REGULAR_EXPRESSION "usage: [a-z_]+ \\[steps, a whole number")
  set_tests_properties(example_compare_algorithms_fractional_steps PROPERTIES LABELS example
    PASS_REGULAR_EXPRESSION "--steps takes a whole number of at least 1, not 1e30")
  add_test(NAME example_compare_algorithms_bad_flag COMMAND compare_algorithms --only a2c)
  set_tests_properties(example_compare_algorithms_bad_flag PROPERTIES LABELS example
    PASS_REGULAR_EXPRESSION "--only takes sac, td3, ddpg or ppo")
  add_test(NAME example_compare_algorithms_bad_products COMMAND compare_algorithms --products fp8)
  set_tests_properties(example_compare_algorithms_bad_products PROPERTIES LABELS example
    PASS_REGULAR_EXPRESSION "--products takes float32 or bfloat16")
  # An unknown flag is named as one, last on the line or before a value (it read as "missing value
  # after --bogus" or "bad value for --bogus").
  foreach(name compare_algorithms train_pendulum)
    foreach(args "--bogus" "--bogus;abc")
      string(REPLACE ";" "_" id "${args}")
      add_test(NAME example_${name}_unknown_flag${id}
        COMMAND ${CMAKE_COMMAND} -DCMD=$<TARGET_FILE:${name}> "-DARGS=${args}" -DCODE=2 "-DEXPECT=${name}: unknown flag:? --bogus"
                -P ${PROJECT_SOURCE_DIR}/tests/cli/expect_exit.cmake)
      set_tests_properties(example_${name}_unknown_flag${id} PROPERTIES LABELS example)
    endforeach()
  endforeach()
  # --help prints the usage on stdout and exits with 0 (it was a bad step count or a missing value).
  foreach(name fit_sine custom_env compare_algorithms train_pendulum)
    add_test(NAME example_${name}_help
      COMMAND ${CMAKE_COMMAND} -DCMD=$<TARGET_FILE:${name}> -DARGS=--help -DCODE=0 "-DEXPECT=^usage: ${name} "
              -P ${PROJECT_SOURCE_DIR}/tests/cli/expect_exit.cmake)
    set_tests_properties(example_${name}_help PROPERTIES LABELS example)
  endforeach()
  # An --out folder that cannot be made is an error, exit code 1 (the throwing create_directories
  # ended the process).
  file(WRITE ${CMAKE_BINARY_DIR}/example-a-file "")
  add_test(NAME example_train_pendulum_bad_out
    COMMAND ${CMAKE_COMMAND} -DCMD=$<TARGET_FILE:train_pendulum> "-DARGS=--steps;10;--out;${CMAKE_BINARY_DIR}/example-a-file/run"
            -DCODE=1 "-DEXPECT=train_pendulum: cannot create [^\n]*example-a-file/run"
            -P ${PROJECT_SOURCE_DIR}/tests/cli/expect_exit.cmake)
  set_tests_properties(example_train_pendulum_bad_out PROPERTIES LABELS example)
endif()

if(SAC_BUILD_TESTS)
  add_test(NAME cli_resume_exact
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-resume
            -P ${PROJECT_SOURCE_DIR}/tests/cli/resume_check.cmake)
  add_test(NAME cli_resume_exact_bf16
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-resume-bf16 "-DEXTRA=--products;bfloat16"
            -P ${PROJECT_SOURCE_DIR}/tests/cli/resume_check.cmake)
  add_test(NAME cli_resume_after_stop
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-resume-after-stop
            -P ${PROJECT_SOURCE_DIR}/tests/cli/resume_after_stop.cmake)
  add_test(NAME cli_ablate_resume
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-ablate-resume
            -P ${PROJECT_SOURCE_DIR}/tests/cli/ablate_resume.cmake)
  add_test(NAME cli_list_envs COMMAND sac_cli list-envs)
  # A run that ends no episode draws no curve, and says nothing of it (sac plot's "has no episodes").
  add_test(NAME cli_short_run COMMAND sac_cli train --steps 10 --quiet --overwrite --out ${CMAKE_BINARY_DIR}/cli-short-run)
  set_tests_properties(cli_short_run PROPERTIES LABELS cli FAIL_REGULAR_EXPRESSION "sac plot|has no episodes")
  find_package(Python3 COMPONENTS Interpreter)
  add_test(NAME cli_eval_options
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-eval-options
            -DPYTHON=$<$<BOOL:${Python3_Interpreter_FOUND}>:${Python3_EXECUTABLE}>
            -P ${PROJECT_SOURCE_DIR}/tests/cli/eval_options.cmake)
  # Every flag that README.md and docs/ give to sac, compare_algorithms or a bench script must be
  # one of that command's (a renamed flag would leave commands in the docs that no longer run).
  if(Python3_Interpreter_FOUND)
    add_test(NAME cli_documented_flags
      COMMAND ${Python3_EXECUTABLE} -B ${PROJECT_SOURCE_DIR}/tests/cli/documented_flags.py ${PROJECT_SOURCE_DIR}
              $<TARGET_FILE:sac_cli> $<TARGET_FILE:compare_algorithms> ${Python3_EXECUTABLE})
    set_tests_properties(cli_documented_flags PROPERTIES LABELS cli)
  endif()
  # Usage errors exit with 2 (CTest sees the code through cmake -E's check below).
  foreach(bad "train;--stepz;10" "train;--gamma;1.5" "train;--env;cartpole" "train;--steps;abc" "train;--products;float16" "eval" "frobnicate")
    string(REPLACE ";" "_" id "${bad}")
    add_test(NAME cli_usage_error_${id}
      COMMAND ${CMAKE_COMMAND} -DCMD=$<TARGET_FILE:sac_cli> "-DARGS=${bad}" -P ${PROJECT_SOURCE_DIR}/tests/cli/expect_exit.cmake)
    set_tests_properties(cli_usage_error_${id} PROPERTIES LABELS cli)
  endforeach()
  # Numbers out of their range get a message naming the range or the field, never a saturated
  # value, a silent run that cannot learn, or an abort on a failed allocation.
  function(sac_cli_refuses id expect)
    add_test(NAME cli_refuses_${id}
      COMMAND ${CMAKE_COMMAND} -DCMD=$<TARGET_FILE:sac_cli> "-DARGS=${ARGN}" "-DEXPECT=${expect}"
              -P ${PROJECT_SOURCE_DIR}/tests/cli/expect_exit.cmake)
    set_tests_properties(cli_refuses_${id} PROPERTIES LABELS cli)
  endfunction()
  sac_cli_refuses(steps_overflow "--steps: 99999999999999999999 is not a whole number from 1 to 9223372036854775807"
                  "train;--steps;99999999999999999999")
  # An empty --out (a shell's "") is named ("cannot create : Invalid argument" before).
  add_test(NAME cli_refuses_empty_out COMMAND sac_cli train --steps 10 --out "")
  set_tests_properties(cli_refuses_empty_out PROPERTIES LABELS cli PASS_REGULAR_EXPRESSION "sac train: bad value: --out is empty")
  sac_cli_refuses(negative_seed "--seed: -1 is not a whole number from 0 to 18446744073709551615" "train;--seed;-1")
  sac_cli_refuses(zero_batch "--batch-size: 0 is not a whole number from 1" "train;--batch-size;0")
  sac_cli_refuses(huge_batch "batch_size must be in \\[1, 65536\\], not 100000" "train;--batch-size;100000")
  sac_cli_refuses(buffer_below_batch "buffer_capacity \\(10\\) must hold one batch \\(batch_size 256\\)"
                  "train;--buffer-size;10;--out;${CMAKE_BINARY_DIR}/cli-refused-1")
  # A finite double that the float32 agent cannot hold (alpha = exp(1e300)): it trained, then failed
  # as an unsaveable log_alpha, after writing the run's logs.
  sac_cli_refuses(log_alpha_beyond_float32 "initial_log_alpha must be in \\[-88.7, 88.7\\]"
                  "train;--initial-log-alpha;1e300;--steps;10;--out;${CMAKE_BINARY_DIR}/cli-refused-2")
  sac_cli_refuses(buffer_size_overflows "out_of_memory: a replay buffer of 18446744073709551615 transitions could not be allocated"
                  "train;--buffer-size;18446744073709551615;--steps;1;--out;${CMAKE_BINARY_DIR}/cli-refused-3")
  if(NOT CMAKE_CXX_FLAGS MATCHES "-fsanitize=[^ ]*address")  # ASan ends the process on a failed operator new
    sac_cli_refuses(buffer_too_large "out_of_memory: a replay buffer of 1000000000000000 transitions could not be allocated"
                    "train;--buffer-size;1000000000000000;--steps;1;--out;${CMAKE_BINARY_DIR}/cli-refused-4")
  endif()
  # A file that cannot be read is named: a checkpoint or metrics.csv exits with 1, a config file with
  # 2 (a usage error). A directory opened as a stream, then threw out of its first read (a
  # checkpoint: std::terminate) or read as an empty file (a config, metrics.csv).
  function(sac_cli_cannot_read id expect)
    add_test(NAME cli_cannot_read_${id}
      COMMAND ${CMAKE_COMMAND} -DCMD=$<TARGET_FILE:sac_cli> "-DARGS=${ARGN}" "-DEXPECT=${expect}" -DCODE=1
              -P ${PROJECT_SOURCE_DIR}/tests/cli/expect_exit.cmake)
    set_tests_properties(cli_cannot_read_${id} PROPERTIES LABELS cli)
  endfunction()
  set(dir ${CMAKE_BINARY_DIR}/cli-a-directory)
  file(MAKE_DIRECTORY ${dir}/metrics.csv)
  sac_cli_cannot_read(missing_checkpoint "io: cannot open [^\n]*no-such-file: No such file" "eval;--checkpoint;${CMAKE_BINARY_DIR}/no-such-file")
  sac_cli_cannot_read(checkpoint_directory "io: cannot open [^\n]*cli-a-directory: a directory" "eval;--checkpoint;${dir}")
  sac_cli_cannot_read(resume_directory "cannot resume from [^\n]*cli-a-directory: io: cannot open [^\n]*: a directory"
                      "train;--resume;${dir};--steps;10;--out;${CMAKE_BINARY_DIR}/cli-refused-5")
  sac_cli_cannot_read(metrics_directory "cannot read [^\n]*cli-a-directory/metrics.csv" "plot;${dir}")
  sac_cli_refuses(config_directory "cannot read config file [^\n]*cli-a-directory: a directory" "train;--config;${dir}")
  # A folder that holds a run is not written over without --overwrite (it was, without a word).
  file(WRITE ${CMAKE_BINARY_DIR}/cli-holds-a-run/eval.csv "step,mean_return,std_return,success_rate\n")
  file(WRITE ${CMAKE_BINARY_DIR}/cli-holds-a-run/ablation/single-q-seed1/checkpoint.safetensors "")
  sac_cli_refuses(out_holds_a_run "sac train: [^\n]*cli-holds-a-run already holds a run \\(eval.csv\\)[^\n]*--overwrite"
                  "train;--steps;10;--out;${CMAKE_BINARY_DIR}/cli-holds-a-run")
  sac_cli_refuses(ablate_out_holds_a_run "sac ablate: [^\n]*single-q-seed1 already holds a run \\(checkpoint.safetensors\\)"
                  "ablate;--steps;10;--seeds;2;--out;${CMAKE_BINARY_DIR}/cli-holds-a-run/ablation")
  # An earlier ablation's table, its run folders gone, is not rewritten either (it was).
  file(WRITE ${CMAKE_BINARY_DIR}/cli-holds-a-table/ablation.csv "mode,seed,final_return\n")
  sac_cli_refuses(ablate_out_holds_a_table "sac ablate: [^\n]*cli-holds-a-table already holds an ablation \\(ablation.csv\\)[^\n]*--overwrite"
                  "ablate;--steps;10;--seeds;1;--out;${CMAKE_BINARY_DIR}/cli-holds-a-table")
  file(WRITE ${CMAKE_BINARY_DIR}/cli-bad-key.ini "steps = 300\nbogus = 1\n")
  sac_cli_refuses(config_unknown_key "cli-bad-key.ini:2: unknown key 'bogus'" "train;--config;${CMAKE_BINARY_DIR}/cli-bad-key.ini")
  # What a message quotes of a file is printable: an escape sequence in a config's key or value
  # (ESC [ 2 J clears the screen) reached the terminal as it was.
  string(ASCII 27 esc)
  file(WRITE ${CMAKE_BINARY_DIR}/cli-escape-key.ini "bo${esc}[2Jgus = 1\n")
  sac_cli_refuses(config_escape_key "cli-escape-key.ini:1: unknown key 'bo\\\\x1b\\[2Jgus'"
                  "train;--config;${CMAKE_BINARY_DIR}/cli-escape-key.ini")
  file(WRITE ${CMAKE_BINARY_DIR}/cli-escape-value.ini "steps = 1${esc}[2J\n")
  sac_cli_refuses(config_escape_value "--steps: 1\\\\x1b\\[2J is not a whole number"
                  "train;--config;${CMAKE_BINARY_DIR}/cli-escape-value.ini")
  # A config file's value that CLI11 refuses is named by its file and line, a flag's value that
  # overrides it too (the message named only the flag, even when the command line's value was good).
  file(WRITE ${CMAKE_BINARY_DIR}/cli-bad-products.ini "seed = 1\nproducts = x\n")
  sac_cli_refuses(config_bad_value_overridden "cli-bad-products.ini:2: --products: x not in \\{float32,bfloat16\\}"
                  "train;--config;${CMAKE_BINARY_DIR}/cli-bad-products.ini;--products;float32")
  file(WRITE ${CMAKE_BINARY_DIR}/cli-bad-gamma.ini "gamma = abc\n")
  sac_cli_refuses(config_unconvertible_value "cli-bad-gamma.ini:1: Could not convert: --gamma = abc"
                  "ablate;--config;${CMAKE_BINARY_DIR}/cli-bad-gamma.ini")
  # A bad flag after a good config file names no file.
  sac_cli_refuses(flag_bad_after_config "sac: --products: x not in"
                  "train;--config;${CMAKE_BINARY_DIR}/cli-gamma-ok.ini;--products;x")
  # An empty value took the next argument as its value; a repeated key and a file naming another
  # passed unsaid (the last value won, the other file was never read).
  file(WRITE ${CMAKE_BINARY_DIR}/cli-no-value.ini "seed = 1\nsteps =\n")
  sac_cli_refuses(config_no_value "cli-no-value.ini:2: 'steps' has no value" "train;--config;${CMAKE_BINARY_DIR}/cli-no-value.ini;--quiet")
  file(WRITE ${CMAKE_BINARY_DIR}/cli-repeated.ini "steps = 300\n# a comment\nsteps = 400\n")
  sac_cli_refuses(config_repeated_key "cli-repeated.ini:3: 'steps' given again \\(first on line 1\\)"
                  "train;--config;${CMAKE_BINARY_DIR}/cli-repeated.ini")
  file(WRITE ${CMAKE_BINARY_DIR}/cli-nested.ini "config = ${CMAKE_BINARY_DIR}/cli-bad-key.ini\n")
  sac_cli_refuses(config_nested "cli-nested.ini:1: a config file cannot name another" "train;--config;${CMAKE_BINARY_DIR}/cli-nested.ini")
  # Two files: the second is read, and it overrides the first (a second --config was ignored before).
  file(WRITE ${CMAKE_BINARY_DIR}/cli-gamma-ok.ini "gamma = 0.9\n")
  file(WRITE ${CMAKE_BINARY_DIR}/cli-gamma-bad.ini "gamma = 1.5\n")
  sac_cli_refuses(config_second_file "sac train: [^\n]*cli-gamma-bad.ini:1: bad value: gamma must be in \\[0, 1\\]"
                  "train;--config;${CMAKE_BINARY_DIR}/cli-gamma-ok.ini;--config=${CMAKE_BINARY_DIR}/cli-gamma-bad.ini;--steps;1;--out;${CMAKE_BINARY_DIR}/cli-refused-6")
  # A value that the options' checks refuse is named by its file and line too: the first line
  # without which the command line is refused otherwise or not at all (it named only the field).
  # A check of two options names the file's line when the other is the command line's.
  file(WRITE ${CMAKE_BINARY_DIR}/cli-log-std.ini "seed = 3\nlog-std-max = -30\n")
  sac_cli_refuses(config_bad_pair "sac ablate: [^\n]*cli-log-std.ini:2: bad value: policy.log_std_min must be < policy.log_std_max"
                  "ablate;--config;${CMAKE_BINARY_DIR}/cli-log-std.ini;--log-std-min;-25")
  file(WRITE ${CMAKE_BINARY_DIR}/cli-batch.ini "batch-size = 512\n")
  sac_cli_refuses(config_batch_over_buffer "cli-batch.ini:1: bad value: buffer_capacity \\(100\\) must hold one batch \\(batch_size 512\\)"
                  "train;--config;${CMAKE_BINARY_DIR}/cli-batch.ini;--buffer-size;100")
  # A flag's bad value over a good file's names no file.
  sac_cli_refuses(flag_bad_value_after_config "sac train: bad value: gamma must be in"
                  "train;--config;${CMAKE_BINARY_DIR}/cli-gamma-ok.ini;--gamma;1.5")
  sac_cli_refuses(eval_episodes_fraction "--episodes: 1.5 is not a whole number" "eval;--checkpoint;x;--episodes;1.5")
  if(EXISTS /dev/full)
    add_test(NAME cli_full_disk
      COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-full-disk
              -P ${PROJECT_SOURCE_DIR}/tests/cli/full_disk.cmake)
    set_tests_properties(cli_full_disk PROPERTIES LABELS cli)
  endif()
  # A training that diverges says so and keeps its last checkpoint (it failed later, at an action
  # the task refused, "Pendulum::step: the action is NaN or Inf").
  add_test(NAME cli_diverged
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-diverged
            -P ${PROJECT_SOURCE_DIR}/tests/cli/diverged.cmake)
  set_tests_properties(cli_diverged PROPERTIES LABELS cli)
  # Ctrl-C or SIGTERM saves the run's checkpoint and logs and stops it, to be resumed (it ended the
  # process, losing every step after the last checkpoint).
  foreach(sig INT TERM)
    add_test(NAME cli_interrupt_${sig}
      COMMAND sh ${PROJECT_SOURCE_DIR}/tests/cli/interrupt.sh $<TARGET_FILE:sac_cli> ${CMAKE_BINARY_DIR}/cli-interrupt-${sig} ${sig})
    set_tests_properties(cli_interrupt_${sig} PROPERTIES LABELS cli)
  endforeach()
  # A run folder takes one run at a time (two wrote the same files at once).
  add_test(NAME cli_folder_in_use
    COMMAND sh ${PROJECT_SOURCE_DIR}/tests/cli/folder_in_use.sh $<TARGET_FILE:sac_cli> ${CMAKE_BINARY_DIR}/cli-folder-in-use)
  set_tests_properties(cli_folder_in_use PROPERTIES LABELS cli)
  # A malformed metrics.csv is named with its line, not an uncaught std::stod exception.
  file(WRITE ${CMAKE_BINARY_DIR}/cli-bad-metrics/metrics.csv "kind,step,return\nepisode,200,abc\n")
  add_test(NAME cli_plot_malformed_metrics COMMAND sac_cli plot ${CMAKE_BINARY_DIR}/cli-bad-metrics)
  set_tests_properties(cli_plot_malformed_metrics PROPERTIES LABELS cli
    PASS_REGULAR_EXPRESSION "metrics.csv:2: not an episode row \\(step,return,...\\): episode,200,abc")
  # Run folders, an --out path and a title whose names hold a newline (gnuplot failed on them).
  add_test(NAME cli_plot_names
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-plot-names
            -P ${PROJECT_SOURCE_DIR}/tests/cli/plot_names.cmake)
  set_tests_properties(cli_plot_names PROPERTIES LABELS cli)
  # sac ablate end to end with tiny budgets: four modes x two seeds, the table and the figure.
  add_test(NAME cli_ablate
    COMMAND sac_cli ablate --env point-reach --hidden 64 --batch-size 32 --steps 300 --start-steps 100 --seeds 2
            --eval-episodes 2 --overwrite --out ${CMAKE_BINARY_DIR}/cli-ablate)
  # 80 runs at once with 2 threads each outnumber the CPUs of any machine under 160: ablate says so on stderr
  # (counting the CPUs the process may run on, as taskset or a cgroup leaves them).
  add_test(NAME cli_ablate_threads_warning
    COMMAND sac_cli ablate --env point-reach --hidden 64 --batch-size 32 --steps 120 --start-steps 100 --seeds 20
            --jobs 80 --threads 2 --eval-episodes 1 --quiet --overwrite --out ${CMAKE_BINARY_DIR}/cli-ablate-threads)
  set_tests_properties(cli_ablate_threads_warning PROPERTIES LABELS cli
    PASS_REGULAR_EXPRESSION "80 runs at once x 2 threads outnumber the CPUs this process may use \\([0-9]+\\)")
  # Plain progress lines into a pipe: one per step shown (the last step's stood twice).
  add_test(NAME cli_progress_lines
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DWORK=${CMAKE_BINARY_DIR}/cli-progress-lines
            -P ${PROJECT_SOURCE_DIR}/tests/cli/progress_lines.cmake)
  set_tests_properties(cli_progress_lines PROPERTIES LABELS cli)
  # sac train's default thread count follows the CPUs the process may use (taskset, from util-linux).
  find_program(SAC_TASKSET taskset REQUIRED)
  add_test(NAME cli_default_threads
    COMMAND ${CMAKE_COMMAND} -DSAC=$<TARGET_FILE:sac_cli> -DTASKSET=${SAC_TASKSET} -DWORK=${CMAKE_BINARY_DIR}/cli-default-threads
            -P ${PROJECT_SOURCE_DIR}/tests/cli/default_threads.cmake)
  set_tests_properties(cli_default_threads PROPERTIES LABELS cli)
  # The checkpoint opens with Python's standard library alone (the safetensors layout).
  if(Python3_Interpreter_FOUND)
    add_test(NAME cli_checkpoint_opens_in_python
      COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/cli/read_checkpoint.py
              ${CMAKE_BINARY_DIR}/cli-ablate/auto-alpha-seed0/checkpoint.safetensors)
    set_tests_properties(cli_checkpoint_opens_in_python PROPERTIES FIXTURES_REQUIRED ablate_runs LABELS cli)
  endif()
  # A Pendulum checkpoint resumed on box2d-pendulum, a task of the same sizes, is refused (it went
  # on without a word, with Pendulum's replay buffer).
  add_test(NAME cli_refuses_resume_other_task
    COMMAND ${CMAKE_COMMAND} -DCMD=$<TARGET_FILE:sac_cli> "-DEXPECT=trained on pendulum, not --env box2d-pendulum"
            "-DARGS=train;--env;box2d-pendulum;--hidden;64;--batch-size;32;--steps;1500;--out;${CMAKE_BINARY_DIR}/cli-refused-7;--resume;${CMAKE_BINARY_DIR}/cli-resume/whole/checkpoint.safetensors"
            -P ${PROJECT_SOURCE_DIR}/tests/cli/expect_exit.cmake)
  set_tests_properties(cli_refuses_resume_other_task PROPERTIES FIXTURES_REQUIRED resume_runs LABELS cli)
  # The runs other tests read: CTest runs these first, even when only the readers are selected.
  set_tests_properties(cli_ablate PROPERTIES FIXTURES_SETUP ablate_runs)
  set_tests_properties(cli_resume_exact PROPERTIES FIXTURES_SETUP resume_runs)
  set_tests_properties(cli_resume_exact cli_resume_exact_bf16 cli_resume_after_stop cli_ablate_resume cli_list_envs cli_eval_options cli_ablate PROPERTIES LABELS cli)
endif()

# The README's C++ snippet is built (not run: it trains for 20k steps), so it cannot go stale.
file(READ ${PROJECT_SOURCE_DIR}/README.md sac_readme)
string(REGEX MATCH "```cpp\n([^`]*)```" sac_readme_block "${sac_readme}")
if(NOT CMAKE_MATCH_1)
  message(FATAL_ERROR "README.md has no ```cpp block")
endif()
file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/readme_example.cpp CONTENT "${CMAKE_MATCH_1}" @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/README.md)
add_executable(readme_example ${CMAKE_CURRENT_BINARY_DIR}/readme_example.cpp)
target_link_libraries(readme_example PRIVATE sac::sac sac_warnings)
