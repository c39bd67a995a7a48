cmake_minimum_required(VERSION 3.24)
project(sphcore VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(SPHCORE_NATIVE "Compile the CPU backend for this machine's instruction set (-march=native)" ON)
option(SPHCORE_BUILD_TESTS "Build the C++ unit tests (ctest)" OFF)
option(SPHCORE_CUDA "Build the CUDA backend when a CUDA compiler is found" ON)
set(SPHCORE_SUM_LANES 4 CACHE STRING
    "Partial sums per neighbour sum (1, 2, 4, 8, 16 or 32; both backends; it sets the rounding order)")
if(NOT SPHCORE_SUM_LANES MATCHES "^(1|2|4|8|16|32)$")
  message(FATAL_ERROR "SPHCORE_SUM_LANES must be 1, 2, 4, 8, 16 or 32, not '${SPHCORE_SUM_LANES}'")
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)

# Eigen comes from the cmeel-eigen wheel: its CMake package lies under <site-packages>/cmeel.prefix.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import os, sys; print(';'.join(p for p in (os.path.join(s, 'cmeel.prefix') for s in sys.path if s) if os.path.isdir(p)))"
  OUTPUT_VARIABLE SPHCORE_CMEEL_PREFIXES OUTPUT_STRIP_TRAILING_WHITESPACE)
list(APPEND CMAKE_PREFIX_PATH ${SPHCORE_CMEEL_PREFIXES})
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
if(NOT pybind11_DIR)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m pybind11 --cmakedir
                  OUTPUT_VARIABLE pybind11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
endif()
find_package(pybind11 CONFIG REQUIRED)

# Flags of the CPU hot loops: vectorisable sqrt (no errno), no FP contraction (each operation rounds
# as on the GPU: see config.hpp), SIMD pragmas, this machine's ISA.
set(SPHCORE_CPU_FLAGS -O3 -fno-math-errno -fno-trapping-math -ffp-contract=off -fopenmp-simd)
if(SPHCORE_NATIVE)
  list(APPEND SPHCORE_CPU_FLAGS -march=native)
endif()
string(REPLACE ";" " " SPHCORE_CPU_FLAGS_STR "${SPHCORE_CPU_FLAGS}")

# --- CUDA: enabled when nvcc exists (CI has it without a GPU) ---
set(SPHCORE_WITH_CUDA OFF)
set(SPHCORE_CUDA_REASON "disabled by SPHCORE_CUDA=OFF")
if(SPHCORE_CUDA)
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
      set(CMAKE_CUDA_ARCHITECTURES 90)
    endif()
    enable_language(CUDA)
    find_package(CUDAToolkit REQUIRED)
    set(SPHCORE_WITH_CUDA ON)
  else()
    set(SPHCORE_CUDA_REASON "no CUDA compiler (nvcc) was found at build time")
  endif()
endif()
if(SPHCORE_WITH_CUDA)
  message(STATUS "sphcore: CUDA backend ON (nvcc ${CMAKE_CUDA_COMPILER_VERSION}, architectures ${CMAKE_CUDA_ARCHITECTURES})")
else()
  message(STATUS "sphcore: CUDA backend OFF: ${SPHCORE_CUDA_REASON}; building the CPU backend only")
endif()

# --- the backends, as one static library shared by the module and the unit tests ---
add_library(sphcore_backends STATIC cpp/src/cpu_solver.cpp cpp/src/cpu_dfsph.cpp cpp/src/cpu_foam.cpp cpp/src/cpu_pressure_solvers.cpp
            cpp/src/obstacle_set.cpp cpp/src/obstacle_loads.cpp cpp/src/probe.cpp)
target_include_directories(sphcore_backends PUBLIC cpp/include)
target_compile_definitions(sphcore_backends PUBLIC SPHCORE_SUM_LANES=${SPHCORE_SUM_LANES})
target_link_libraries(sphcore_backends PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
target_compile_options(sphcore_backends PRIVATE $<$<COMPILE_LANGUAGE:CXX>:${SPHCORE_CPU_FLAGS}>)
set_target_properties(sphcore_backends PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(SPHCORE_WITH_CUDA)
  # The backend's translation units, one a stage (cuda/*.cu: a new stage or pressure solver is picked
  # up without a line here); separable compilation stays off (each .cu launches its own kernels).
  file(GLOB SPHCORE_CUDA_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cuda/*.cu")
  target_sources(sphcore_backends PRIVATE ${SPHCORE_CUDA_SOURCES})
  target_compile_definitions(sphcore_backends PUBLIC SPHCORE_WITH_CUDA
    SPHCORE_CUDA_ARCHS="${CMAKE_CUDA_ARCHITECTURES}" SPHCORE_NVCC_VERSION="${CMAKE_CUDA_COMPILER_VERSION}")
  target_compile_options(sphcore_backends PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:-O3 --fmad=false -lineinfo>)
  set_target_properties(sphcore_backends PROPERTIES CUDA_SEPARABLE_COMPILATION OFF CUDA_RUNTIME_LIBRARY Static)
  target_link_libraries(sphcore_backends PUBLIC CUDA::cudart_static)
else()
  target_sources(sphcore_backends PRIVATE cpp/src/cuda_unavailable.cpp)
  target_compile_definitions(sphcore_backends PRIVATE SPHCORE_CUDA_REASON="${SPHCORE_CUDA_REASON}")
endif()

pybind11_add_module(_core MODULE cpp/src/bindings.cpp)
target_link_libraries(_core PRIVATE sphcore_backends)
target_compile_definitions(_core PRIVATE SPHCORE_VERSION="${PROJECT_VERSION}"
                                         SPHCORE_CPU_FLAGS="${SPHCORE_CPU_FLAGS_STR}")
install(TARGETS _core DESTINATION sphcore)
install(DIRECTORY shaders/ DESTINATION sphcore/shaders FILES_MATCHING PATTERN "*.glsl" PATTERN "*.vert" PATTERN "*.frag" PATTERN "*.comp")

if(SPHCORE_BUILD_TESTS)
  enable_testing()
  add_executable(sphcore_unit_tests cpp/tests/test_main.cpp)
  target_link_libraries(sphcore_unit_tests PRIVATE sphcore_backends)
  target_compile_options(sphcore_unit_tests PRIVATE ${SPHCORE_CPU_FLAGS})
  add_test(NAME sphcore_unit_tests COMMAND sphcore_unit_tests)
endif()
