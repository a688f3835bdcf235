# python: the pybind11 extension `_meshpipe` and the pure-Python package `meshpipe` around it.
#
# Build tree: ${CMAKE_BINARY_DIR}/python/meshpipe/ holds the extension and a copy of the package,
# so `PYTHONPATH=<build>/python python3 -c "import meshpipe"` works without installing.
# Install: both go to <site-packages of Python3_EXECUTABLE under CMAKE_INSTALL_PREFIX>/meshpipe
# (override with -DMESHPIPE_PYTHON_INSTALL_DIR=<dir>, relative to the prefix or absolute).
find_package(Python3 COMPONENTS Interpreter Development REQUIRED)
find_package(pybind11 CONFIG REQUIRED)

set(MESHPIPE_PY_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/meshpipe)

# pybind11 turns on LTO unless told otherwise; it makes the (single-threaded) link of the
# module several times slower for no measurable gain in the bindings, so keep it off here
# unless the user asked for it globally.
if(NOT DEFINED CMAKE_INTERPROCEDURAL_OPTIMIZATION)
  set(CMAKE_INTERPROCEDURAL_OPTIMIZATION OFF)
endif()

file(GLOB MESHPIPE_PY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(_meshpipe MODULE ${MESHPIPE_PY_SOURCES})
target_link_libraries(_meshpipe PRIVATE meshpipe_ops)
target_include_directories(_meshpipe PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(_meshpipe PRIVATE MESHPIPE_VERSION="${PROJECT_VERSION}")
# $<1:...> keeps multi-config generators from appending a per-config subdirectory.
set_target_properties(_meshpipe PROPERTIES LIBRARY_OUTPUT_DIRECTORY
                                           $<1:${MESHPIPE_PY_PACKAGE_DIR}>)

# Copy the pure-Python files next to the extension (re-copied whenever one changes).
file(GLOB MESHPIPE_PY_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/meshpipe/*.py)
set(MESHPIPE_PY_COPIES)
foreach(src ${MESHPIPE_PY_FILES})
  get_filename_component(name ${src} NAME)
  set(dst ${MESHPIPE_PY_PACKAGE_DIR}/${name})
  add_custom_command(OUTPUT ${dst}
                     COMMAND ${CMAKE_COMMAND} -E make_directory ${MESHPIPE_PY_PACKAGE_DIR}
                     COMMAND ${CMAKE_COMMAND} -E copy_if_different ${src} ${dst}
                     DEPENDS ${src}
                     COMMENT "Copying meshpipe/${name}")
  list(APPEND MESHPIPE_PY_COPIES ${dst})
endforeach()
add_custom_target(meshpipe_python_files ALL DEPENDS ${MESHPIPE_PY_COPIES})
add_dependencies(_meshpipe meshpipe_python_files)

# Where `import meshpipe` finds the package once installed: the interpreter's platlib for the
# install prefix, computed relative to the prefix so that `cmake --install --prefix` works.
# Debian's default scheme `posix_local` inserts "/local" after the base (it is meant to be used
# with base /usr and gives /usr/local/lib/python3.X/dist-packages); undo that so that prefix
# /usr/local gives /usr/local/lib/python3.X/dist-packages, which Debian's python3 has on
# sys.path, instead of /usr/local/local/...
set(MESHPIPE_PYTHON_INSTALL_DIR "" CACHE STRING
    "Install directory of the meshpipe package's parent (empty: the interpreter's platlib)")
if(MESHPIPE_PYTHON_INSTALL_DIR)
  set(MESHPIPE_PY_SITE ${MESHPIPE_PYTHON_INSTALL_DIR})
else()
  set(MESHPIPE_PY_SITE_SCRIPT [=[
import sysconfig
get_default = getattr(sysconfig, 'get_default_scheme', None) or sysconfig._get_default_scheme
scheme = get_default()
base = '/@meshpipe-prefix@'
path = sysconfig.get_path('platlib', scheme, vars={'base': base, 'platbase': base})
path = path.replace('\\', '/')
if scheme == 'posix_local' and path.startswith(base + '/local/'):
    path = base + path[len(base) + len('/local'):]
print(path[len(base) + 1:] if path.startswith(base + '/') else path, end='')
]=])
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "${MESHPIPE_PY_SITE_SCRIPT}"
                  OUTPUT_VARIABLE MESHPIPE_PY_SITE
                  RESULT_VARIABLE MESHPIPE_PY_SITE_RC)
  if(NOT MESHPIPE_PY_SITE_RC EQUAL 0 OR MESHPIPE_PY_SITE STREQUAL "")
    message(FATAL_ERROR "Cannot ask ${Python3_EXECUTABLE} for its site-packages directory; "
                        "set MESHPIPE_PYTHON_INSTALL_DIR")
  endif()
endif()
if(IS_ABSOLUTE "${MESHPIPE_PY_SITE}")
  set(MESHPIPE_PY_SITE_SHOWN ${MESHPIPE_PY_SITE})
else()
  set(MESHPIPE_PY_SITE_SHOWN ${CMAKE_INSTALL_PREFIX}/${MESHPIPE_PY_SITE})
endif()
message(STATUS "meshpipe Python package (${Python3_EXECUTABLE}) installs to "
               "${MESHPIPE_PY_SITE_SHOWN}/meshpipe")

install(TARGETS _meshpipe LIBRARY DESTINATION ${MESHPIPE_PY_SITE}/meshpipe)
install(FILES ${MESHPIPE_PY_FILES} DESTINATION ${MESHPIPE_PY_SITE}/meshpipe)
