# tools: the meshpipe command line and the synthetic scan generator.
file(GLOB TOOLS_LIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER TOOLS_LIB_SOURCES EXCLUDE REGEX ".*/main\\.cpp$")
if(NOT TOOLS_LIB_SOURCES)
  # Nothing here yet: keep the target so that dependents link.
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/empty.cpp "")
  set(TOOLS_LIB_SOURCES ${CMAKE_CURRENT_BINARY_DIR}/empty.cpp)
endif()
add_library(meshpipe_tools STATIC ${TOOLS_LIB_SOURCES})
target_link_libraries(meshpipe_tools PUBLIC meshpipe_ops)
# `meshpipe run` executes this interpreter (the one the Python module is built for).
if(NOT Python3_EXECUTABLE)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
target_compile_definitions(meshpipe_tools PRIVATE MESHPIPE_PYTHON="${Python3_EXECUTABLE}"
                           MESHPIPE_BUILD_PYTHONPATH="${CMAKE_BINARY_DIR}/python")
add_executable(meshpipe main.cpp)
target_link_libraries(meshpipe PRIVATE meshpipe_tools)
install(TARGETS meshpipe RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
