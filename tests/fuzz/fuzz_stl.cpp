// libFuzzer harness of the STL reader (ooc/io/stl_io.h): the input is the whole file (binary or
// ascii). Each input is read twice, as load_mesh() does (default options: welded) and lenient,
// unwelded, in batches of 3, each time into a CheckingSink that builds and checks the mesh.
#include "ooc/io/stl_io.h"
#include "tests/fuzz/fuzz_util.h"

using namespace meshpipe;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::single_thread();
  static fuzz::InputFile file("fuzz.stl");
  const std::string& path = file.write(data, size);
  fuzz::read_and_check(read_stl, path, ReadOptions{});
  ReadOptions lenient;
  lenient.lenient = true;
  lenient.weld_stl = false;
  lenient.batch_size = 3;
  fuzz::read_and_check(read_stl, path, lenient);
  return 0;
}
