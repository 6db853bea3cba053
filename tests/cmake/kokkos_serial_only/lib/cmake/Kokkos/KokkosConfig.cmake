# A stand-in for an installed Kokkos without the backend the preset needs (Serial only): the
# configure must refuse it, naming its backends (tests/CMakeLists.txt, configure.*).
set(Kokkos_VERSION 4.6.1)
set(Kokkos_DEVICES SERIAL)
