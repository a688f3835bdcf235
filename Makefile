# MeshPipe: the two commands a newcomer needs are `make demo` and `make test`.
# Everything builds in build/ (Release) and installs under $(PREFIX).

PREFIX     ?= /usr/local
BUILD      ?= build
PYTHON     ?= /usr/bin/python3
JOBS       ?= $(shell nproc)
WERROR     ?= $(if $(CI),ON,OFF)
CMAKE_ARGS ?=

.PHONY: all setup configure build install demo test sanitize bench format clean

all: build

setup:
	bash tools/setup.sh

configure: setup
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release \
	  -DCMAKE_INSTALL_PREFIX=$(PREFIX) -DPython3_EXECUTABLE=$(PYTHON) \
	  -DMESHPIPE_WERROR=$(WERROR) $(CMAKE_ARGS)

build: configure
	cmake --build $(BUILD) -j $(JOBS)

install: build
	cmake --install $(BUILD)

# Generate a scan-like mesh with the project's own generator, write it, read it back, report.
demo: install
	bash tools/demo.sh

# Every test: C++ (ctest) and Python (pytest, against the installed module).
test: install
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)
	$(PYTHON) -m pytest -q tests/python

# The same C++ tests under AddressSanitizer and UndefinedBehaviorSanitizer.
sanitize: setup
	cmake -S . -B build-sanitize -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DMESHPIPE_SANITIZE=ON -DMESHPIPE_PYTHON=OFF -DMESHPIPE_BENCH=OFF \
	  -DMESHPIPE_WERROR=$(WERROR) $(CMAKE_ARGS)
	cmake --build build-sanitize -j $(JOBS)
	cd build-sanitize && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --output-on-failure -j $(JOBS)

bench: build
	bash bench/run.sh $(BUILD)

format:
	clang-format -i $$(git ls-files '*.cpp' '*.h')

clean:
	rm -rf $(BUILD) build-sanitize
