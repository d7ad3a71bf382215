# A separate project that uses the installed sac package, as a user's would.
cmake_minimum_required(VERSION 3.28)
project(sac_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_EXTENSIONS OFF)
find_package(sac CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE sac::nn)
