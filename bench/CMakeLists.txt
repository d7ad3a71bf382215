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
