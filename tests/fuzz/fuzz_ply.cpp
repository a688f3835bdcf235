// libFuzzer harness of the PLY reader (ooc/io/ply_io.h): the input is the whole file. Each input
// is read twice, as load_mesh() does (default options) and lenient in batches of 3 (every batch
// boundary and skipping path), each time into a CheckingSink that builds and checks the mesh.
#include "ooc/io/ply_io.h"
#include "tests/fuzz/fuzz_util.h"

using namespace meshpipe;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::single_thread();
  static fuzz::InputFile file("fuzz.ply");
  const std::string& path = file.write(data, size);
  fuzz::read_and_check(read_ply, path, ReadOptions{});
  ReadOptions lenient;
  lenient.lenient = true;
  lenient.batch_size = 3;
  fuzz::read_and_check(read_ply, path, lenient);
  return 0;
}
