// libFuzzer harness of the OBJ reader (ooc/io/obj_io.h): the input is the whole file. Each input
// is read twice, strict as load_mesh() does (but in batches of 4096: the reader reserves its
// batch arrays up front, and 3 MiB of fresh pages per read would make the fuzzer ten times
// slower) and lenient in batches of 3, each time into a CheckingSink that builds and checks the
// mesh.
#include "ooc/io/obj_io.h"
#include "tests/fuzz/fuzz_util.h"

using namespace meshpipe;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::single_thread();
  static fuzz::InputFile file("fuzz.obj");
  const std::string& path = file.write(data, size);
  ReadOptions strict;
  strict.batch_size = 4096;
  fuzz::read_and_check(read_obj, path, strict);
  ReadOptions lenient;
  lenient.lenient = true;
  lenient.batch_size = 3;
  fuzz::read_and_check(read_obj, path, lenient);
  return 0;
}
