cmake_minimum_required(VERSION 3.28)
project(sac VERSION 0.1.0 DESCRIPTION "Soft Actor-Critic in C++20 modules" LANGUAGES CXX)

# C++20 named modules need CMake >= 3.28, Ninja and Clang >= 17 (we use clang++-19). GCC 12 cannot
# build them (CMake finds no module dependency scanner); see docs/building.md.
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(SAC_NATIVE "Optimise for the build machine (-march=native); consumers inherit it" OFF)
option(SAC_BUILD_TESTS "Build the doctest suites" ${PROJECT_IS_TOP_LEVEL})
option(SAC_BUILD_LEARNING_TESTS "Build the learning suites too (ctest -L learning; the asan preset leaves them out)" ON)
option(SAC_BUILD_BENCH "Build the Google Benchmark microbenchmarks" ${PROJECT_IS_TOP_LEVEL})
option(SAC_BUILD_EXAMPLES "Build the examples" ${PROJECT_IS_TOP_LEVEL})

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(range-v3 REQUIRED)
find_package(box2d REQUIRED)
find_package(Threads REQUIRED)

include(cmake/sac_module.cmake)

# Flags that must be identical for a module and every file that imports it (clang rejects a BMI
# built with another -march), so they travel with the targets, to consumers too.
add_library(sac_options INTERFACE)
set_target_properties(sac_options PROPERTIES EXPORT_NAME options)
target_compile_features(sac_options INTERFACE cxx_std_20)
target_compile_definitions(sac_options INTERFACE
  # Eigen's GEMM packing buffers on the stack, not the heap: 5x faster here and allocation-free.
  EIGEN_STACK_ALLOCATION_LIMIT=1048576)
# No FMA contraction anywhere: an environment's bits then do not depend on the build
# (explicit FMA inside Eigen's matrix kernels is unaffected).
target_compile_options(sac_options INTERFACE -ffp-contract=off $<$<BOOL:${SAC_NATIVE}>:-march=native>)

# Warnings as errors for the project's own code only (dependencies are system includes).
add_library(sac_warnings INTERFACE)
target_compile_options(sac_warnings INTERFACE -Wall -Wextra -Wpedantic -Werror)

sac_module(core
  FILES modules/core/core.cppm modules/core/contract.cppm modules/core/expected.cppm modules/core/printable.cppm
        modules/core/rng.cppm modules/core/aligned_buffer.cppm modules/core/safetensors.cppm
        modules/core/pair_runner.cppm modules/core/atomic_file.cppm
  DEPS Threads::Threads)
sac_module(nn
  FILES modules/nn/nn.cppm modules/nn/eigen.cppm modules/nn/linear.cppm modules/nn/activation.cppm
        modules/nn/sequential.cppm modules/nn/adam.cppm modules/nn/parameters.cppm
        modules/nn/small_gemm.cppm modules/nn/orthogonal.cppm modules/nn/float32_range.cppm
  SOURCES modules/nn/orthogonal.cpp
  DEPS sac_core Eigen3::Eigen range-v3::range-v3)

sac_module(rl
  FILES modules/rl/rl.cppm modules/rl/environment.cppm modules/rl/wrappers.cppm modules/rl/replay_buffer.cppm
        modules/rl/policy.cppm modules/rl/critic.cppm modules/rl/options.cppm modules/rl/agent.cppm modules/rl/td3.cppm modules/rl/normalizer.cppm
        modules/rl/train.cppm modules/rl/ppo.cppm modules/rl/options_text.cppm modules/rl/checkpoint.cppm
  DEPS sac_nn)

sac_module(envs
  FILES envs/envs.cppm envs/pendulum.cppm envs/point_reach.cppm
  DEPS sac_rl)
# Only this target sees Box2D.
sac_module(box2d
  FILES envs/box2d/box2d.cppm envs/box2d/world.cppm envs/box2d/pendulum.cppm envs/box2d/reacher.cppm
  DEPS sac_envs box2d::box2d)

# The umbrella module `import sac;`.
sac_module(all FILES modules/sac.cppm DEPS sac_box2d)
set_target_properties(sac_all PROPERTIES EXPORT_NAME sac)

if(SAC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SAC_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(SAC_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()

include(cmake/sac_install.cmake)
