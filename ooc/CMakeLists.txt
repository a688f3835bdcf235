# ooc: out-of-core meshes, by layer (each library links only the ones below it):
#   io/     file formats: streaming readers and writers, partial files published on success
#   store/  the store on disk: chunk files, their codec, the manifest, commits, verify
#   .       the runtime: the chunk cache, ChunkedMesh, seam index and matching, the executor,
#           export
#   import/ the import pipeline (a file of any size to a store)
# Chunk file checksums (Debian libxxhash-dev) and manifest.json (Debian nlohmann-json3-dev,
# header-only, used in .cpp files only).
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
find_package(nlohmann_json 3.2 REQUIRED)

file(GLOB IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp)
add_library(meshpipe_io STATIC ${IO_SOURCES})
target_link_libraries(meshpipe_io PUBLIC meshpipe_core)

file(GLOB STORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/store/*.cpp)
add_library(meshpipe_store STATIC ${STORE_SOURCES})
target_link_libraries(meshpipe_store PUBLIC meshpipe_io PkgConfig::LZ4
                      PRIVATE PkgConfig::XXHASH nlohmann_json::nlohmann_json)

file(GLOB RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(meshpipe_runtime STATIC ${RUNTIME_SOURCES})
target_link_libraries(meshpipe_runtime PUBLIC meshpipe_store)

file(GLOB IMPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/import/*.cpp)
add_library(meshpipe_import STATIC ${IMPORT_SOURCES})
target_link_libraries(meshpipe_import PUBLIC meshpipe_runtime)

# Everything above core, for the layers above (ops, python, tools, tests).
add_library(meshpipe_ooc INTERFACE)
target_link_libraries(meshpipe_ooc INTERFACE meshpipe_import)
