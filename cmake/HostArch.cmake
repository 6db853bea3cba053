# -march= for the CPU kernels from SILODEM_CPU_ARCH. "auto" runs a probe on the build machine
# and takes the highest x86-64 level it supports (v4 = AVX-512, v3 = AVX2 + FMA, v2): the
# binary then runs on this machine and on any of that level or above. On a cluster whose
# login node differs from its compute nodes, build on a compute node or name the level.
# Off x86-64 there is no -march= to give: the result is "" whatever was asked.
function(silodem_resolve_cpu_arch requested out)
  if(NOT CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
    if(requested AND NOT requested STREQUAL "auto")
      message(STATUS "silodem: SILODEM_CPU_ARCH=${requested} ignored on ${CMAKE_SYSTEM_PROCESSOR}")
    endif()
    set(${out} "" PARENT_SCOPE)
    return()
  endif()
  if(NOT requested STREQUAL "auto")
    set(${out} "${requested}" PARENT_SCOPE)
    return()
  endif()
  if(CMAKE_CROSSCOMPILING)
    message(STATUS "silodem: cross-compiling, SILODEM_CPU_ARCH=auto takes x86-64-v3")
    set(${out} "x86-64-v3" PARENT_SCOPE)
    return()
  endif()
  try_run(probe_ran probe_built ${CMAKE_BINARY_DIR}/cpu_level_probe
          ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/cpu_level_probe.cpp
          RUN_OUTPUT_VARIABLE level)
  string(STRIP "${level}" level)
  if(NOT probe_built OR NOT probe_ran EQUAL 0 OR NOT level MATCHES "^x86-64")
    message(WARNING "silodem: the CPU level probe failed; SILODEM_CPU_ARCH=auto takes x86-64-v3")
    set(level "x86-64-v3")
  endif()
  set(${out} "${level}" PARENT_SCOPE)
endfunction()
