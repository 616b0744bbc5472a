cmake_minimum_required(VERSION 3.25)
project(gaga VERSION 0.1.0 LANGUAGES CXX)

# GAGA: Genetic Algorithm Gait Analysis. See README.md.
#   GAGA_CORE_ONLY=ON builds only core/ and its tests (no gRPC, SQLite or protobuf).
option(GAGA_CORE_ONLY "Build only the science core and its tests" OFF)
option(GAGA_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GAGA_BUILD_BENCH "Build the benchmarks" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Warnings for our own targets only (generated protobuf code is exempt).
add_library(gaga_warnings INTERFACE)
target_compile_options(gaga_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                       -Wno-sign-conversion -Wno-missing-field-initializers -Werror=return-type)

find_package(Threads REQUIRED)
find_package(absl REQUIRED)

if(GAGA_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()

add_subdirectory(core)
if(NOT GAGA_CORE_ONLY)
  find_package(Protobuf REQUIRED)
  find_package(gRPC CONFIG REQUIRED)
  find_package(spdlog REQUIRED)
  find_package(CLI11 CONFIG REQUIRED)
  add_subdirectory(proto)
  add_subdirectory(storage)
  add_subdirectory(server)
  add_subdirectory(client)
  add_subdirectory(web)
endif()

if(GAGA_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(GAGA_BUILD_BENCH AND NOT GAGA_CORE_ONLY)
  add_subdirectory(bench)
endif()
