cmake_minimum_required(VERSION 3.25)
project(silodem VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SILODEM_BUILD_TESTS "Build the GoogleTest suites" ON)
option(SILODEM_BUILD_PERF "Build the benchmarks in perf/" ON)
# Host instruction set for the CPU kernels (cmake/HostArch.cmake): "auto" (default) takes the
# highest x86-64 level the build machine runs (x86-64-v4 = AVX-512 where there is one, else
# x86-64-v3 = AVX2 + FMA, ...); or name a level or a CPU ("native" for this machine only), or
# "" for the compiler's baseline.
set(SILODEM_CPU_ARCH "auto" CACHE STRING "-march= for host code: auto, a level, a CPU, or ''")
include(cmake/HostArch.cmake)
silodem_resolve_cpu_arch("${SILODEM_CPU_ARCH}" SILODEM_HOST_MARCH)
if(SILODEM_HOST_MARCH)
  message(STATUS "silodem: host code built with -march=${SILODEM_HOST_MARCH}")
else()
  message(STATUS "silodem: host code built for the compiler's default instruction set")
endif()

include(cmake/Kokkos.cmake)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3.9 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
# MPI spreads `silodem sweep` over ranks (mpirun -n K); without it a sweep runs on one node.
option(SILODEM_MPI "Build silodem sweep with MPI (Open MPI from Debian)" ON)
if(SILODEM_MPI)
  find_package(MPI COMPONENTS CXX)
endif()

# Device code: everything that includes Kokkos. With a CUDA Kokkos these sources go through
# Kokkos' compiler launcher; nothing else does.
add_library(silodem_engine STATIC
  kernels/engine.cpp
  kernels/simulation.cpp)
target_include_directories(silodem_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(silodem_engine PUBLIC Kokkos::kokkos)
target_compile_options(silodem_engine PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wall -Wextra>)
# Nothing reads errno: without this, g++ guards every square root of the force passes with a
# test and a branch to libm for a negative argument. Results are the same to the bit.
target_compile_options(silodem_engine PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-fno-math-errno>)
# The device scalar (kernels/types.hpp): one per build; `silodem info` and summary.json say
# which. The accuracy study runs each (perf/accuracy/precision.sh).
set(SILODEM_PRECISION "double" CACHE STRING "device scalars: double, mixed or float")
set_property(CACHE SILODEM_PRECISION PROPERTY STRINGS double mixed float)
if(SILODEM_PRECISION STREQUAL "float")
  target_compile_definitions(silodem_engine PUBLIC SILODEM_PRECISION_FLOAT)
elseif(SILODEM_PRECISION STREQUAL "mixed")
  target_compile_definitions(silodem_engine PUBLIC SILODEM_PRECISION_MIXED)
elseif(NOT SILODEM_PRECISION STREQUAL "double")
  message(FATAL_ERROR
    "SILODEM_PRECISION = '${SILODEM_PRECISION}': allowed values are double, mixed, float")
endif()
if(SILODEM_HOST_MARCH)
  # For a CUDA Kokkos this reaches the host compiler through nvcc_wrapper.
  target_compile_options(silodem_engine PUBLIC -march=${SILODEM_HOST_MARCH})
endif()
# `silodem info` and summary.json say which, so a figure names the instruction set it ran on.
set_property(SOURCE kernels/simulation.cpp APPEND PROPERTY COMPILE_DEFINITIONS
             "SILODEM_HOST_MARCH=\"${SILODEM_HOST_MARCH}\"")

# Host code: scenes, I/O, statistics, CLI. Plain C++, no Kokkos headers.
# The default scene of `silodem run` with no scene file, compiled in so that the binary
# works from anywhere.
file(READ ${PROJECT_SOURCE_DIR}/silo/scenes/quasi2d.toml SILODEM_DEFAULT_SCENE)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/silo/scenes/quasi2d.toml)
configure_file(cmake/default_scene.cpp.in ${PROJECT_BINARY_DIR}/generated/default_scene.cpp @ONLY)

add_library(silodem_host STATIC
  host/scene.cpp
  host/timestep.cpp
  host/output.cpp
  host/motion.cpp
  host/run.cpp
  host/protocol.cpp
  host/checkpoint.cpp
  host/silo_run.cpp
  host/ensemble.cpp
  host/csv_table.cpp
  host/analysis.cpp
  host/analysis_cli.cpp
  host/sweep.cpp
  host/shipped_files.cpp
  silo/geometry.cpp
  host/accuracy.cpp
  ${PROJECT_BINARY_DIR}/generated/default_scene.cpp)
target_include_directories(silodem_host PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(silodem_host PUBLIC
  fmt::fmt nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus hdf5::hdf5 Eigen3::Eigen
  $<LINK_ONLY:silodem_engine>)
target_compile_options(silodem_host PRIVATE -Wall -Wextra)
if(SILODEM_MPI AND MPI_CXX_FOUND)
  target_link_libraries(silodem_host PUBLIC MPI::MPI_CXX)
  target_compile_definitions(silodem_host PRIVATE SILODEM_HAVE_MPI)
  message(STATUS "silodem: sweep with MPI (${MPI_CXX_LIBRARY_VERSION_STRING})")
endif()
target_compile_definitions(silodem_host PRIVATE SILODEM_VERSION="${PROJECT_VERSION}")

# What silodem ships beside its binary (host/shipped_files.hpp): staged in the build tree as
# <build>/share/silodem, so that the build's binary finds it the way an installed one does,
# and installed from there.
include(GNUInstallDirs)
set(SILODEM_SHARE "${PROJECT_BINARY_DIR}/share/silodem")
set(_shipped
  "silo/plots/plot_sweep.py:plots"
  "silo/plots/plot_accuracy.py:plots")
foreach(dir scenes sweeps examples data)
  file(GLOB _files RELATIVE ${PROJECT_SOURCE_DIR} CONFIGURE_DEPENDS
       ${PROJECT_SOURCE_DIR}/silo/${dir}/*.toml ${PROJECT_SOURCE_DIR}/silo/${dir}/*.csv)
  foreach(f ${_files})
    list(APPEND _shipped "${f}:${dir}")
  endforeach()
endforeach()
foreach(entry ${_shipped})
  string(REPLACE ":" ";" entry "${entry}")
  list(GET entry 0 from)
  list(GET entry 1 to)
  get_filename_component(name ${from} NAME)
  configure_file(${PROJECT_SOURCE_DIR}/${from} ${SILODEM_SHARE}/${to}/${name} COPYONLY)
endforeach()
install(DIRECTORY ${SILODEM_SHARE} DESTINATION ${CMAKE_INSTALL_DATADIR})
file(RELATIVE_PATH SILODEM_DATA_FROM_BIN "${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}"
     "${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_DATADIR}/silodem")
set_property(SOURCE host/shipped_files.cpp APPEND PROPERTY COMPILE_DEFINITIONS
             "SILODEM_DATA_FROM_BIN=\"${SILODEM_DATA_FROM_BIN}\"")

add_executable(silodem host/main.cpp)
target_link_libraries(silodem PRIVATE silodem_host CLI11::CLI11
  $<LINK_ONLY:silodem_engine> $<LINK_ONLY:Kokkos::kokkos>)
target_compile_options(silodem PRIVATE -Wall -Wextra)
target_compile_definitions(silodem PRIVATE SILODEM_VERSION_STRING="${PROJECT_VERSION}"
  SILODEM_KOKKOS_ORIGIN="Kokkos ${Kokkos_VERSION}, ${SILODEM_KOKKOS_ORIGIN}")
install(TARGETS silodem RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

if(SILODEM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SILODEM_BUILD_PERF)
  add_subdirectory(perf)
endif()
