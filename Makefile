# MeshPipe: the two commands a newcomer needs are `make demo` and `make test`.
# Everything builds in build/ (Release) and installs under $(PREFIX).

PREFIX     ?= /usr/local
BUILD      ?= build
PYTHON     ?= /usr/bin/python3
JOBS       ?= $(shell nproc)
WERROR     ?= $(if $(CI),ON,OFF)
CMAKE_ARGS ?=
FUZZ_SECONDS ?= 60

.PHONY: all setup configure build install demo test sanitize tsan fuzz fuzz-smoke bench format clean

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

# Every test: C++ (ctest), Python (pytest, against the installed module), the fuzz smoke run.
test: install
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)
	$(PYTHON) -m pytest -q tests/python
	$(MAKE) fuzz-smoke

# The same C++ tests under AddressSanitizer and UndefinedBehaviorSanitizer.
sanitize: setup
	cmake -S . -B build-sanitize -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DMESHPIPE_SANITIZE=ON -DMESHPIPE_PYTHON=OFF -DMESHPIPE_BENCH=OFF \
	  -DMESHPIPE_WERROR=$(WERROR) $(CMAKE_ARGS)
	cmake --build build-sanitize -j $(JOBS)
	cd build-sanitize && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --output-on-failure -j $(JOBS)

# The C++ tests under ThreadSanitizer (build-tsan/), against Debian's oneTBB rebuilt with TSan
# from its source package (tools/tsan_tbb.sh; the installed library hides its synchronization
# from TSan; tests/tsan.supp names the other libraries). Any report fails the run.
tsan: setup
	bash tools/tsan_tbb.sh build-tsan
	cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DMESHPIPE_TSAN=ON -DMESHPIPE_PYTHON=OFF -DMESHPIPE_BENCH=OFF \
	  -DMESHPIPE_WERROR=$(WERROR) $(CMAKE_ARGS)
	cmake --build build-tsan -j $(JOBS)
	cd build-tsan && LD_LIBRARY_PATH=$(CURDIR)/build-tsan/tbb-tsan/lib \
	  TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 \
	  suppressions=$(CURDIR)/tests/tsan.supp" ctest --output-on-failure -j $(JOBS) --timeout 1200

# The parsers under libFuzzer (tests/fuzz), built with clang-14, ASan and UBSan in build-fuzz/:
# each harness runs FUZZ_SECONDS on its corpus; a crash, sanitizer report, leak, hang or huge
# allocation fails the target and leaves the input in build-fuzz/artifacts/.
fuzz: setup
	cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DCMAKE_CXX_COMPILER=clang++-14 -DMESHPIPE_FUZZ=ON -DMESHPIPE_PYTHON=OFF \
	  -DMESHPIPE_BENCH=OFF -DMESHPIPE_TESTS=OFF
	cmake --build build-fuzz -j $(JOBS)
	bash tests/fuzz/run.sh build-fuzz $(FUZZ_SECONDS)

# The same, 20 seconds per harness (a step of `make test`).
fuzz-smoke:
	$(MAKE) fuzz FUZZ_SECONDS=20

bench: build
	bash bench/run.sh $(BUILD)

format:
	clang-format -i $$(git ls-files '*.cpp' '*.h')

clean:
	rm -rf $(BUILD) build-sanitize build-tsan build-fuzz
