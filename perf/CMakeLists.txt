add_executable(silodem_bench_packing bench_packing.cpp)
target_link_libraries(silodem_bench_packing PRIVATE silodem_engine silodem_host)
add_executable(silodem_long_run stability/long_run.cpp)
target_link_libraries(silodem_long_run PRIVATE silodem_engine silodem_host)
add_executable(silodem_stability_limits stability/stability_limits.cpp)
target_link_libraries(silodem_stability_limits PRIVATE silodem_engine silodem_host)
add_executable(silodem_bench_bandwidth bench_bandwidth.cpp)
target_link_libraries(silodem_bench_bandwidth PRIVATE silodem_engine)
# A Kokkos Tools library (perf/host_waits.cpp): where the host waits on the device, by label.
# Plain C++ (the tools interface is a C ABI), so it builds the same for every backend.
add_library(silodem_host_waits SHARED host_waits.cpp)
# The ensemble's turns (host/baton.hpp): plain C++, no engine.
add_executable(silodem_bench_baton bench_baton.cpp)
target_link_libraries(silodem_bench_baton PRIVATE silodem_host CLI11::CLI11)
