cmake_minimum_required(VERSION 3.20)
project(diffustereo VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# The Python module links the static module libraries into a shared object.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# ASan + UBSan for the test suite (build-asan/ in CI, which runs it with
# UBSAN_OPTIONS=halt_on_error=1 so a finding fails its test).
option(DIFFUSTEREO_SANITIZE "Build with ASan + UBSan" OFF)
# libFuzzer targets for the file parsers only (needs clang; scripts/fuzz.sh).
option(DIFFUSTEREO_FUZZ "Build the libFuzzer targets (clang)" OFF)
if(DIFFUSTEREO_SANITIZE OR DIFFUSTEREO_FUZZ)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(DIFFUSTEREO_SANITIZE)
  # -O1 (after the build type's -O3, so it wins): the sanitizers' usual level;
  # GCC compiles the instrumented code 2.5x faster than at -O3 (geometry/rig.cc:
  # 47 vs 117 s), which is most of CI's sanitizer phase.
  add_compile_options(-O1)
endif()
if(DIFFUSTEREO_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "DIFFUSTEREO_FUZZ needs clang (CXX=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link -fno-sanitize-recover=all -g)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d video)
find_package(Ceres REQUIRED)
find_package(embree 3 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(assimp REQUIRED)
find_package(OpenMP REQUIRED)
find_package(TIFF REQUIRED)
find_package(Open3D REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark QUIET)
# Debian's interpreter: the one the setup installs numpy and pytest for (a
# pyenv or venv python3 earlier on PATH may have neither).
if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 REQUIRED COMPONENTS Interpreter)

enable_testing()
include(GoogleTest)

# Source directory of bundled data (body model, models), compiled into the
# binaries as the default search location.
set(DIFFUSTEREO_DATA_DIR ${CMAKE_SOURCE_DIR}/data)

# ds_add_test(NAME SOURCES... LIBS ...): one gtest binary per module.
function(ds_add_test name)
  if(DIFFUSTEREO_FUZZ)
    return()  # the fuzz build has fuzzers, not tests
  endif()
  # LOCK: tests sharing a resource (e.g. the local Slurm's ports) run one at
  # a time under ctest -j.
  cmake_parse_arguments(ARG "" "LOCK" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} ds_util_testing
                        GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    DIFFUSTEREO_TEST_DATA_DIR="${DIFFUSTEREO_DATA_DIR}")
  set(lock)
  if(ARG_LOCK)
    set(lock RESOURCE_LOCK ${ARG_LOCK})
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1;OMP_WAIT_POLICY=PASSIVE" ${lock})
endfunction()

add_subdirectory(src/diffustereo)
# No upward #include between the modules, and a test of that checker.
add_test(NAME layers COMMAND ${Python3_EXECUTABLE}
         ${CMAKE_SOURCE_DIR}/scripts/check_layers.py ${CMAKE_SOURCE_DIR})
add_test(NAME layers.checker COMMAND ${Python3_EXECUTABLE} -m pytest -q
         -p no:cacheprovider ${CMAKE_SOURCE_DIR}/scripts/check_layers_test.py)
set_tests_properties(layers.checker PROPERTIES ENVIRONMENT PYTHONDONTWRITEBYTECODE=1)
# Benchmarks time the Release build; the sanitizer and fuzz builds skip them.
if(benchmark_FOUND AND NOT DIFFUSTEREO_FUZZ AND NOT DIFFUSTEREO_SANITIZE)
  add_subdirectory(bench)
endif()
