# Test executables (one per layer, doctest's main shared), compile-fail checks, the install
# consumer check and, under ASan, the symbolizer probe. Labels: unit, allocation, compile_fail,
# consumer, determinism, learning.
add_library(sac_doctest_main OBJECT doctest_main.cpp)
target_link_libraries(sac_doctest_main PUBLIC doctest::doctest)

find_package(doctest REQUIRED)

# sac_test(<name> LABELS <labels...> SOURCES <files...> LIBS <targets...>)
function(sac_test name)
  cmake_parse_arguments(ARG "" "" "LABELS;SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES} $<TARGET_OBJECTS:sac_doctest_main>)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} doctest::doctest sac_warnings)
  add_test(NAME ${name} COMMAND ${name} --no-intro --no-version)
  set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABELS}")
endfunction()

sac_test(core_tests LABELS unit
  SOURCES core/expected_test.cpp core/contract_test.cpp core/rng_test.cpp core/aligned_buffer_test.cpp core/pair_runner_test.cpp
  LIBS sac::core)
set_tests_properties(core_tests PROPERTIES TIMEOUT 120)  # a lost wake-up in PairRunner would hang
sac_test(nn_tests LABELS unit
  SOURCES nn/linear_test.cpp nn/activation_test.cpp nn/sequential_test.cpp nn/adam_test.cpp nn/parameters_test.cpp
          nn/small_gemm_test.cpp nn/orthogonal_test.cpp
  LIBS sac::nn)
sac_test(nn_allocation_tests LABELS allocation
  SOURCES nn/allocation_test.cpp support/allocation_counter.cpp
  LIBS sac::nn)

# Compile-fail checks: each file is a target left out of `all`; the test builds it and passes only
# when the build fails with the named static_assert (a regression that lets it compile is caught).
# sac_compile_fail(<name> <source> <regex> <libs...>)
function(sac_compile_fail name source regex)
  add_executable(${name} EXCLUDE_FROM_ALL ${source})
  target_link_libraries(${name} PRIVATE ${ARGN})
  add_test(NAME ${name}
    COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target ${name})
  set_tests_properties(${name} PROPERTIES LABELS compile_fail PASS_REGULAR_EXPRESSION "${regex}"
    RESOURCE_LOCK build_tree)
endfunction()
sac_compile_fail(cf_linear_wrong_rows compile_fail/linear_wrong_rows.cpp SAC_BATCH_ROWS_DO_NOT_MATCH_LAYER_INPUT sac::nn)
sac_compile_fail(cf_layers_do_not_chain compile_fail/layers_do_not_chain.cpp SAC_LAYERS_DO_NOT_CHAIN sac::nn)
sac_compile_fail(cf_mlp_wrong_input compile_fail/mlp_wrong_input.cpp SAC_BATCH_ROWS_DO_NOT_MATCH_LAYER_INPUT sac::nn)
sac_compile_fail(cf_agent_env_mismatch compile_fail/agent_env_mismatch.cpp SAC_OBSERVATION_SIZE_MISMATCH sac::envs)
sac_compile_fail(cf_td3_env_mismatch compile_fail/td3_env_mismatch.cpp SAC_ACTION_SIZE_MISMATCH sac::envs)
sac_compile_fail(cf_ppo_env_mismatch compile_fail/ppo_env_mismatch.cpp SAC_OBSERVATION_SIZE_MISMATCH sac::envs)
# The concept check fails first, naming the unmet requirement (the template is constrained).
sac_compile_fail(cf_not_an_environment compile_fail/not_an_environment.cpp "constraints not satisfied|Environment" sac::rl)

# The installed package works from a separate project: install, configure tests/consumer against
# the install tree, build it and run it.
add_test(NAME consumer
  COMMAND ${CMAKE_COMMAND}
    -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
    -DWORK_DIR=${CMAKE_BINARY_DIR}/consumer-check -DCXX=${CMAKE_CXX_COMPILER}
    -DCXX_FLAGS=${CMAKE_CXX_FLAGS} -DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/check.cmake)
set_tests_properties(consumer PROPERTIES LABELS consumer RESOURCE_LOCK build_tree)

sac_test(rl_tests LABELS unit
  SOURCES rl/environment_static_test.cpp rl/wrappers_test.cpp rl/replay_buffer_test.cpp rl/policy_test.cpp
          rl/critic_test.cpp rl/agent_test.cpp rl/td3_test.cpp rl/checkpoint_test.cpp rl/normalizer_test.cpp
          rl/ppo_test.cpp rl/train_test.cpp
  LIBS sac::envs)
if(SAC_BUILD_LEARNING_TESTS)
  sac_test(rl_learning_tests LABELS learning SOURCES rl/learning_test.cpp LIBS sac::rl)
endif()
sac_test(rl_allocation_tests LABELS allocation SOURCES rl/allocation_test.cpp support/allocation_counter.cpp LIBS sac::rl)

sac_test(envs_tests LABELS unit SOURCES envs/pendulum_test.cpp envs/point_reach_test.cpp LIBS sac::envs)
sac_test(box2d_tests LABELS unit SOURCES envs/box2d_test.cpp LIBS sac::box2d)
sac_test(golden_tests LABELS "determinism" SOURCES envs/golden_test.cpp LIBS sac::box2d)
target_compile_definitions(golden_tests PRIVATE SAC_GOLDEN_DIR="${CMAKE_CURRENT_SOURCE_DIR}/envs/golden")
if(SAC_BUILD_LEARNING_TESTS)
  sac_test(point_reach_learning_tests LABELS learning SOURCES envs/point_reach_learning_test.cpp LIBS sac::envs)
endif()

# Under AddressSanitizer (the asan preset): a probe that reads one past a vector's end. Its report
# must name the function, file and line; bare addresses mean the symbolizer is missing.
if(CMAKE_CXX_FLAGS MATCHES "-fsanitize=[^ ]*address")
  add_executable(sanitizer_probe support/sanitizer_probe.cpp)
  add_test(NAME sanitizer_report_symbolized COMMAND sanitizer_probe)
  # An exit (code 1) rather than the preset's abort: CTest fails an aborted test whatever it printed.
  set_tests_properties(sanitizer_report_symbolized PROPERTIES LABELS unit ENVIRONMENT "ASAN_OPTIONS=abort_on_error=0"
    PASS_REGULAR_EXPRESSION "heap-buffer-overflow.*in overflow_by_one.*sanitizer_probe\\.cpp:[0-9]+")
endif()
