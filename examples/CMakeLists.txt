# Examples: built with the project and run by the tests (label `example`) with small step counts.
# sac_example(<name> <libs...>)
function(sac_example name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} sac_warnings)
endfunction()
sac_example(fit_sine sac::nn)
sac_example(train_pendulum sac::sac)
sac_example(custom_env sac::sac)
if(SAC_BUILD_TESTS)
  add_test(NAME example_fit_sine COMMAND fit_sine 300)
  add_test(NAME example_train_pendulum
    COMMAND train_pendulum --steps 600 --start-steps 300 --eval-every 0 --out ${CMAKE_BINARY_DIR}/runs/example)
  add_test(NAME example_custom_env COMMAND custom_env 800)
  set_tests_properties(example_fit_sine example_train_pendulum example_custom_env PROPERTIES LABELS example)
  # A bad flag is a usage error with exit code 2.
  add_test(NAME example_train_pendulum_bad_flag COMMAND train_pendulum --stepz 10)
  set_tests_properties(example_train_pendulum_bad_flag PROPERTIES LABELS example WILL_FAIL TRUE)
endif()
