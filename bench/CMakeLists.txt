# Google Benchmark microbenchmarks. Build with the release preset; run e.g.
#   build/release/bench/nn_bench --benchmark_min_time=0.2
find_package(benchmark REQUIRED)

# sac_bench(<name> <source> <libs...>)
function(sac_bench name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${ARGN} benchmark::benchmark sac_warnings)
endfunction()

sac_bench(nn_bench nn_bench.cpp sac::nn)
sac_bench(sac_bench sac_bench.cpp sac::sac)

# bench/compare (run by hand: it needs Debian's python3-torch) reads sac_bench's rows by name; this
# checks them without torch, so that a renamed row fails a test instead of a run minutes in.
if(SAC_BUILD_TESTS AND SAC_BUILD_EXAMPLES)
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_Interpreter_FOUND)
    add_test(NAME bench_compare_rows COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/compare --check
             --sac-bench $<TARGET_FILE:sac_bench> --sac $<TARGET_FILE:sac_cli>)
    set_tests_properties(bench_compare_rows PROPERTIES LABELS unit)
  endif()
endif()
