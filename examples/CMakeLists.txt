# Examples: built with the project and run by the tests (label `example`) with small step counts.
add_executable(fit_sine fit_sine.cpp)
target_link_libraries(fit_sine PRIVATE sac::nn sac_warnings)
if(SAC_BUILD_TESTS)
  add_test(NAME example_fit_sine COMMAND fit_sine 300)
  set_tests_properties(example_fit_sine PROPERTIES LABELS example)
endif()
