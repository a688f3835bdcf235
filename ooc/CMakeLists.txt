# ooc: file formats (streaming readers and writers), the chunk store and cache.
file(GLOB OOC_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT OOC_SOURCES)
  # Nothing here yet: keep the target so that dependents link.
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/empty.cpp "")
  set(OOC_SOURCES ${CMAKE_CURRENT_BINARY_DIR}/empty.cpp)
endif()
# Chunk file checksums (Debian libxxhash-dev) and manifest.json (Debian nlohmann-json3-dev,
# header-only, used in .cpp files only).
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
find_package(nlohmann_json 3.2 REQUIRED)
add_library(meshpipe_ooc STATIC ${OOC_SOURCES})
target_link_libraries(meshpipe_ooc PUBLIC meshpipe_core PkgConfig::LZ4
                      PRIVATE PkgConfig::XXHASH nlohmann_json::nlohmann_json)
