find_package(GTest REQUIRED)
include(GoogleTest)

# Engine tests: one source set, built for whatever backend Kokkos was built with.
add_executable(silodem_engine_tests
  engine/main.cpp
  engine/test_contact_law.cpp
  engine/test_impacts.cpp
  engine/test_neighbor_list.cpp
  engine/test_springs.cpp
  engine/test_silo_hooks.cpp
  engine/test_perturb_drive.cpp
  engine/test_walls.cpp
  engine/test_conservation.cpp
  engine/test_ensemble.cpp
  engine/test_thread_ranges.cpp)
target_link_libraries(silodem_engine_tests PRIVATE silodem_engine silodem_host GTest::gtest)
gtest_discover_tests(silodem_engine_tests DISCOVERY_MODE PRE_TEST
  PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;OMP_PROC_BIND=false")

# Host tests: scenes, time steps, output. Plain C++.
add_executable(silodem_host_tests
  host/test_scene.cpp
  host/test_timestep.cpp
  host/test_output.cpp
  host/test_protocol.cpp
  host/test_motion.cpp
  host/test_analysis.cpp
  host/test_sweep_tables.cpp
  host/test_ensemble_overrides.cpp
  host/test_baton.cpp)
target_link_libraries(silodem_host_tests PRIVATE silodem_host GTest::gtest_main)
target_compile_definitions(silodem_host_tests PRIVATE SILODEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(silodem_host_tests DISCOVERY_MODE PRE_TEST)

# Silo scenes on the real engine, through the Kokkos-free facade. Plain C++.
add_executable(silodem_silo_tests silo/main.cpp silo/test_silo.cpp)
target_link_libraries(silodem_silo_tests PRIVATE silodem_host GTest::gtest)
target_compile_definitions(silodem_silo_tests PRIVATE SILODEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(silodem_silo_tests DISCOVERY_MODE PRE_TEST
  PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;OMP_PROC_BIND=false")

# The command line, end to end: good input runs and writes readable outputs, bad input fails
# with a clear message. Debian's python3 has h5py (python3-h5py).
find_program(SILODEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT SILODEM_PYTHON)
  find_program(SILODEM_PYTHON NAMES python3 REQUIRED)
endif()
foreach(mode outputs bad_input info reproducible silo blowup analysis sweep accuracy ensemble)
  add_test(NAME cli.${mode} COMMAND ${SILODEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli/check_cli.py
    $<TARGET_FILE:silodem> ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/cli_${mode} ${mode})
  set_tests_properties(cli.${mode} PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;OMP_PROC_BIND=false")
endforeach()

# The install: `cmake --install` into a prefix that is then moved, and silodem run, sweep and
# plot from there.
add_test(NAME cli.install COMMAND ${SILODEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli/check_install.py
  ${CMAKE_COMMAND} ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/cli_install)

# The configure's refusals (cmake/Kokkos.cmake): a Kokkos archive that is missing or not the
# pinned release, an installed Kokkos too old or without the backend. Each configures a
# scratch tree and must stop with the message that names the problem.
set(_bad_kokkos
  "missing_archive|-DSILODEM_KOKKOS_ARCHIVE=${CMAKE_CURRENT_BINARY_DIR}/no-such-kokkos.tar.gz|no-such-kokkos.tar.gz': no such file.*SHA-256 b9d70e4653b87a06dbb48d63291bf248058c7c7db4bd91979676ad5609bb1a3a"
  "wrong_archive|-DSILODEM_KOKKOS_ARCHIVE=${PROJECT_SOURCE_DIR}/tests/cli/tiny_silo.toml|tiny_silo.toml': SHA-256 is [0-9a-f]+, expected b9d70e4653b87a06dbb48d63291bf248058c7c7db4bd91979676ad5609bb1a3a"
  "old_kokkos|-DKokkos_ROOT=${CMAKE_CURRENT_SOURCE_DIR}/cmake/kokkos_3.4|Kokkos 3.4.1 at .*kokkos_3.4.* is older than 4.4"
  "no_backend|-DKokkos_ROOT=${CMAKE_CURRENT_SOURCE_DIR}/cmake/kokkos_serial_only|Kokkos 4.6.1 at .*kokkos_serial_only.* has the backends SERIAL, without OPENMP")
foreach(case ${_bad_kokkos})
  string(REPLACE "|" ";" case "${case}")
  list(GET case 0 name)
  list(GET case 1 option)
  list(GET case 2 message)
  # CMake wraps a long message at its spaces.
  string(REPLACE " " "[ \n]+" message "${message}")
  add_test(NAME configure.${name}
    COMMAND ${CMAKE_COMMAND} -E env --unset=Kokkos_ROOT
      ${CMAKE_COMMAND} -S ${PROJECT_SOURCE_DIR} -B ${CMAKE_CURRENT_BINARY_DIR}/configure_${name}
      -G ${CMAKE_GENERATOR} -DSILODEM_KOKKOS_BACKEND=openmp ${option})
  # The message decides (a refused configure exits 1 whatever the cause).
  set_tests_properties(configure.${name} PROPERTIES PASS_REGULAR_EXPRESSION "${message}")
endforeach()

# The shipped literature table (silo/data): pi3 recomputed on every row, and its rows against
# the source in ../shared/data when that is there (the comparison is skipped, and said so,
# when it is not).
add_test(NAME data.literature_materials COMMAND ${SILODEM_PYTHON}
  ${CMAKE_CURRENT_SOURCE_DIR}/data/check_literature_materials.py ${PROJECT_SOURCE_DIR})

# Stability: the blow-up watch and stress cases (reduced forms; the full sweeps live in perf/).
add_executable(silodem_stability_tests engine/main.cpp stability/test_blowup.cpp
  stability/test_extremes.cpp)
target_link_libraries(silodem_stability_tests PRIVATE silodem_engine silodem_host GTest::gtest)
gtest_discover_tests(silodem_stability_tests DISCOVERY_MODE PRE_TEST
  PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;OMP_PROC_BIND=false")

# The regression benchmark set in its smoke mode (tiny sizes, no timing verdict), so that
# perf/regress never rots. Needs the benchmark programs of perf/.
if(SILODEM_BUILD_PERF)
  add_test(NAME perf.regress_smoke COMMAND ${SILODEM_PYTHON} ${PROJECT_SOURCE_DIR}/perf/regress
    --smoke --build ${PROJECT_BINARY_DIR} --keep ${CMAKE_CURRENT_BINARY_DIR}/regress_smoke)
  set_tests_properties(perf.regress_smoke PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;OMP_PROC_BIND=false")
  # The same set from two given builds (as on the device machine, with carried builds).
  add_test(NAME perf.regress_builds_smoke COMMAND ${SILODEM_PYTHON} ${PROJECT_SOURCE_DIR}/perf/regress
    --smoke --builds ${PROJECT_BINARY_DIR} ${PROJECT_BINARY_DIR})
  set_tests_properties(perf.regress_builds_smoke PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;OMP_PROC_BIND=false")
  # The host-waits tool (perf/host_waits.cpp) loaded into a short run.
  add_test(NAME perf.host_waits COMMAND ${SILODEM_PYTHON} ${PROJECT_SOURCE_DIR}/perf/host_waits_check.py
    $<TARGET_FILE:silodem> $<TARGET_FILE:silodem_host_waits> ${PROJECT_SOURCE_DIR}
    ${CMAKE_CURRENT_BINARY_DIR}/host_waits)
  set_tests_properties(perf.host_waits PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;OMP_PROC_BIND=false")
  # The baton benchmark (perf/bench_baton.cpp) in a few turns: it ends and reports each count.
  add_test(NAME perf.bench_baton_smoke
    COMMAND $<TARGET_FILE:silodem_bench_baton> --members 1 --members 5 --turns 3 --repeat 2)
  set_tests_properties(perf.bench_baton_smoke PROPERTIES
    PASS_REGULAR_EXPRESSION "\"members\": 1,.*\n.*\"members\": 5, \"turns\": 3, \"median_us_per_turn\"")
endif()

# Every header compiles on its own: one translation unit per header, that includes it alone.
# Not part of the default build; the test builds it, so CI catches a header that leans on what
# its includer happened to include first.
set(SILODEM_HEADER_UNITS)
file(GLOB SILODEM_HEADERS CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/kernels/*.hpp ${PROJECT_SOURCE_DIR}/host/*.hpp
  ${PROJECT_SOURCE_DIR}/silo/*.hpp ${PROJECT_SOURCE_DIR}/tests/engine/*.hpp)
foreach(header ${SILODEM_HEADERS})
  file(RELATIVE_PATH relative ${PROJECT_SOURCE_DIR} ${header})
  string(REPLACE "/" "__" unit ${relative})
  set(unit ${CMAKE_CURRENT_BINARY_DIR}/header_units/${unit}.cpp)
  file(CONFIGURE OUTPUT ${unit} CONTENT "#include \"${relative}\"\n")
  list(APPEND SILODEM_HEADER_UNITS ${unit})
endforeach()
add_library(silodem_headers_alone OBJECT EXCLUDE_FROM_ALL ${SILODEM_HEADER_UNITS})
target_link_libraries(silodem_headers_alone PRIVATE silodem_host silodem_engine GTest::gtest)
add_test(NAME headers.compile_alone
  COMMAND ${CMAKE_COMMAND} --build ${PROJECT_BINARY_DIR} --target silodem_headers_alone --parallel 2)

# The other device precisions compile (CI builds and runs one, double): the engine's sources
# in float and in mixed, unoptimised, not linked or run. Built by the test, as above.
foreach(precision FLOAT MIXED)
  string(TOLOWER ${precision} name)
  add_library(silodem_engine_${name}_compiles OBJECT EXCLUDE_FROM_ALL
    ${PROJECT_SOURCE_DIR}/kernels/engine.cpp ${PROJECT_SOURCE_DIR}/kernels/simulation.cpp)
  target_include_directories(silodem_engine_${name}_compiles PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(silodem_engine_${name}_compiles PRIVATE Kokkos::kokkos)
  target_compile_definitions(silodem_engine_${name}_compiles PRIVATE SILODEM_PRECISION_${precision})
  target_compile_options(silodem_engine_${name}_compiles PRIVATE -O0
    $<$<CXX_COMPILER_ID:GNU>:-Wall -Wextra -Werror=narrowing>)
endforeach()
add_test(NAME build.float_and_mixed_engines_compile
  COMMAND ${CMAKE_COMMAND} --build ${PROJECT_BINARY_DIR} --parallel 2
    --target silodem_engine_float_compiles silodem_engine_mixed_compiles)
