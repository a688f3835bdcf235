// libFuzzer harness of the selection file parsers: ChunkedBitset::parse (core/selection.h) on
// the whole input, and selection_from_bytes (ops/select.h: "MPSL", element kind, bitset) on the
// input and on "MPSL" + kind + input. What parses must be in canonical form
// (check_invariants()) and serialize back to bytes that parse to an equal bitset.
#include <optional>

#include "core/selection.h"
#include "ops/select.h"
#include "tests/fuzz/fuzz_util.h"

using namespace meshpipe;

namespace {

void check_bits(const ChunkedBitset& b) {
  const std::string broken = b.check_invariants();
  FUZZ_CHECK(broken.empty(), "parsed bitset breaks its invariants: " + broken);
  const std::vector<uint8_t> bytes = b.serialize();
  const ChunkedBitset again = ChunkedBitset::parse(bytes, "fuzz/again");
  FUZZ_CHECK(again == b, "parse(serialize(bits)) differs");
  FUZZ_CHECK(again.serialize() == bytes, "serialize(parse(serialize(bits))) differs");
}

void check_file(const std::vector<uint8_t>& bytes) {
  std::optional<Selection> s;
  try {
    s = selection_from_bytes(bytes, "fuzz/selection");
  } catch (const Error&) {
    return;
  }
  check_bits(s->bits());
  FUZZ_CHECK(selection_from_bytes(selection_to_bytes(*s), "fuzz/again") == *s,
             "selection_from_bytes(selection_to_bytes(sel)) differs");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::single_thread();
  std::optional<ChunkedBitset> b;
  try {
    b = ChunkedBitset::parse(data, size, "fuzz/bits");
  } catch (const Error&) {
  }
  if (b) check_bits(*b);

  std::vector<uint8_t> bytes(data, data + size);
  check_file(bytes);
  // The same bytes as the bitset of a selection file (the kind taken from the first byte).
  std::vector<uint8_t> file = {'M', 'P', 'S', 'L',
                               static_cast<uint8_t>(size > 0 ? data[0] % 5 : 0)};
  file.insert(file.end(), data, data + size);
  check_file(file);
  return 0;
}
