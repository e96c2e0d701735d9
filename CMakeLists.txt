# One build for every C++ core of the project: the libraries, their pybind11 modules and their
# GoogleTest tests. scikit-build-core drives it from pyproject.toml; `ctest --test-dir build/py` runs
# the C++ tests.
cmake_minimum_required(VERSION 3.18)
project(mmr LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(MMR_BUILD_TESTS "Build the GoogleTest tests of the C++ cores" ON)

# Warnings on for the project's own targets only (third-party headers are included as SYSTEM).
function(mmr_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
endfunction()

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

if(MMR_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

add_subdirectory(components/lidar_legs_cpp)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/components/vision/CMakeLists.txt)
  add_subdirectory(components/vision)
endif()
