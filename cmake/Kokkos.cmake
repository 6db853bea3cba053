# Kokkos: an installed one if there is one, else the pinned release built inside this build.
#
#   SILODEM_KOKKOS_BACKEND  openmp | cuda: what the build needs (the presets set it)
#   Kokkos_ROOT             an installed Kokkos (cache or environment); the presets' default
#                           prefixes /opt/kokkos/<backend> are looked at too
#   SILODEM_KOKKOS_ARCHIVE  a local kokkos-4.6.01.tar.gz to build from, when none is installed
#
# Without an installed Kokkos, FetchContent builds 4.6.01 from, in order: SILODEM_KOKKOS_ARCHIVE,
# ../shared/third_party/kokkos-4.6.01.tar.gz beside the repository, the upstream release. Its
# build lives in the build tree (_deps/), so a rerun builds nothing again. An installed Kokkos
# that is too old or lacks the backend is refused, never silently replaced.
#
# Sets SILODEM_KOKKOS_ORIGIN (one line for `silodem info`).

set(SILODEM_KOKKOS_PINNED 4.6.01)
set(SILODEM_KOKKOS_SHA256 b9d70e4653b87a06dbb48d63291bf248058c7c7db4bd91979676ad5609bb1a3a)
set(SILODEM_KOKKOS_URL
    https://github.com/kokkos/kokkos/releases/download/${SILODEM_KOKKOS_PINNED}/kokkos-${SILODEM_KOKKOS_PINNED}.tar.gz)

set(SILODEM_KOKKOS_BACKEND "openmp" CACHE STRING "Kokkos backend: openmp or cuda")
set_property(CACHE SILODEM_KOKKOS_BACKEND PROPERTY STRINGS openmp cuda)
set(SILODEM_KOKKOS_ARCHIVE "" CACHE FILEPATH
    "kokkos-${SILODEM_KOKKOS_PINNED}.tar.gz to build when no Kokkos is installed")
if(SILODEM_KOKKOS_BACKEND STREQUAL "openmp")
  set(_silodem_kokkos_device OPENMP)
elseif(SILODEM_KOKKOS_BACKEND STREQUAL "cuda")
  set(_silodem_kokkos_device CUDA)
else()
  message(FATAL_ERROR
    "SILODEM_KOKKOS_BACKEND = '${SILODEM_KOKKOS_BACKEND}': allowed values are openmp, cuda")
endif()

# A given archive is checked whether or not it ends up used: bad input is refused.
function(silodem_check_kokkos_archive path)
  if(NOT EXISTS "${path}" OR IS_DIRECTORY "${path}")
    message(FATAL_ERROR
      "SILODEM_KOKKOS_ARCHIVE = '${path}': no such file. Give the Kokkos "
      "${SILODEM_KOKKOS_PINNED} release archive, SHA-256 ${SILODEM_KOKKOS_SHA256}.")
  endif()
  file(SHA256 "${path}" _sha)
  if(NOT _sha STREQUAL SILODEM_KOKKOS_SHA256)
    message(FATAL_ERROR
      "SILODEM_KOKKOS_ARCHIVE = '${path}': SHA-256 is ${_sha}, expected "
      "${SILODEM_KOKKOS_SHA256} (the Kokkos ${SILODEM_KOKKOS_PINNED} release archive).")
  endif()
endfunction()
if(SILODEM_KOKKOS_ARCHIVE)
  silodem_check_kokkos_archive("${SILODEM_KOKKOS_ARCHIVE}")
endif()

# Kokkos_ROOT (cache or environment) wins; otherwise the preset's default prefix.
if(NOT DEFINED Kokkos_ROOT AND NOT DEFINED ENV{Kokkos_ROOT} AND SILODEM_DEFAULT_KOKKOS_ROOT)
  set(Kokkos_ROOT "${SILODEM_DEFAULT_KOKKOS_ROOT}")
endif()
# A Kokkos fetched by an earlier configure of this build tree is not an installed one.
if(NOT SILODEM_KOKKOS_FETCHED)
  find_package(Kokkos QUIET)
endif()

if(Kokkos_FOUND)
  if(Kokkos_VERSION VERSION_LESS 4.4)
    message(FATAL_ERROR
      "Kokkos ${Kokkos_VERSION} at ${Kokkos_DIR} is older than 4.4, which silodem needs. "
      "Point Kokkos_ROOT at a newer install, or remove it from the search path to build the "
      "pinned ${SILODEM_KOKKOS_PINNED} here.")
  endif()
  if(NOT _silodem_kokkos_device IN_LIST Kokkos_DEVICES)
    message(FATAL_ERROR
      "Kokkos ${Kokkos_VERSION} at ${Kokkos_DIR} has the backends ${Kokkos_DEVICES}, "
      "without ${_silodem_kokkos_device}, which SILODEM_KOKKOS_BACKEND = "
      "${SILODEM_KOKKOS_BACKEND} needs. Point Kokkos_ROOT at a Kokkos with it, or remove it "
      "from the search path to build the pinned ${SILODEM_KOKKOS_PINNED} here.")
  endif()
  set(SILODEM_KOKKOS_ORIGIN "installed, ${Kokkos_DIR}")
  if(SILODEM_KOKKOS_ARCHIVE)
    message(STATUS "silodem: SILODEM_KOKKOS_ARCHIVE is not used: an installed Kokkos was found")
  endif()
else()
  set(_archive_beside "${PROJECT_SOURCE_DIR}/../shared/third_party/kokkos-${SILODEM_KOKKOS_PINNED}.tar.gz")
  if(SILODEM_KOKKOS_ARCHIVE)
    set(_kokkos_source "${SILODEM_KOKKOS_ARCHIVE}")
  elseif(EXISTS "${_archive_beside}")
    get_filename_component(_kokkos_source "${_archive_beside}" REALPATH)
    silodem_check_kokkos_archive("${_kokkos_source}")
  else()
    set(_kokkos_source "${SILODEM_KOKKOS_URL}")
  endif()
  set(SILODEM_KOKKOS_ORIGIN "built here from ${_kokkos_source}")
  message(STATUS "silodem: no Kokkos installed; building Kokkos ${SILODEM_KOKKOS_PINNED} "
                 "(${SILODEM_KOKKOS_BACKEND}) from ${_kokkos_source}")

  set(Kokkos_ENABLE_SERIAL ON CACHE BOOL "" FORCE)
  set(Kokkos_ENABLE_OPENMP ON CACHE BOOL "" FORCE)
  set(Kokkos_ENABLE_TESTS OFF CACHE BOOL "" FORCE)
  set(Kokkos_ENABLE_EXAMPLES OFF CACHE BOOL "" FORCE)
  set(_patch "")
  if(SILODEM_KOKKOS_BACKEND STREQUAL "cuda")
    set(Kokkos_ENABLE_CUDA ON CACHE BOOL "" FORCE)
    set(Kokkos_ARCH_HOPPER90 ON CACHE BOOL "" FORCE)
    # CUDA 13's runtime signatures and nvcc_wrapper's default architecture; the patched code
    # chooses by CUDART_VERSION, so the same tree builds against CUDA 12.
    find_program(SILODEM_PATCH patch REQUIRED)
    set(_patch PATCH_COMMAND ${SILODEM_PATCH} -p1 --forward --batch -i
               ${CMAKE_CURRENT_LIST_DIR}/kokkos-${SILODEM_KOKKOS_PINNED}-cuda13.patch)
  endif()
  include(FetchContent)
  FetchContent_Declare(kokkos
    URL "${_kokkos_source}"
    URL_HASH SHA256=${SILODEM_KOKKOS_SHA256}
    DOWNLOAD_EXTRACT_TIMESTAMP ON
    ${_patch})
  FetchContent_GetProperties(kokkos)
  if(NOT kokkos_POPULATED)
    FetchContent_Populate(kokkos)
    # Built for silodem only: none of it is installed with silodem (it links statically).
    add_subdirectory(${kokkos_SOURCE_DIR} ${kokkos_BINARY_DIR} EXCLUDE_FROM_ALL)
  endif()
  set(SILODEM_KOKKOS_FETCHED ON CACHE INTERNAL "Kokkos comes from FetchContent in this tree")
  set(Kokkos_VERSION ${SILODEM_KOKKOS_PINNED})
endif()
message(STATUS "silodem: Kokkos ${Kokkos_VERSION}, ${SILODEM_KOKKOS_ORIGIN}")
