# A stand-in for an installed Kokkos too old for silodem (Debian 12's Trilinos ships 3.4):
# the configure must refuse it by name and version (tests/CMakeLists.txt, configure.*).
set(Kokkos_VERSION 3.4.1)
set(Kokkos_DEVICES OPENMP SERIAL)
